//! Where a glTF document places its meshes: the world matrix of every instance of each mesh in
//! the default scene (node `matrix` or TRS, composed down the node tree), for `preview`.

use glam::{Mat3, Mat4, Quat, Vec3};
use serde_json::Value;

/// For each mesh of `json`, the world matrices of the nodes of the default scene (`scene`, else
/// the first) that draw it. A document with no scene draws each mesh once, untransformed.
/// Node cycles (invalid glTF) are cut at the first repeat.
pub(crate) fn mesh_instances(json: &Value) -> Vec<Vec<Mat4>> {
    let meshes = json["meshes"].as_array().map_or(0, Vec::len);
    let mut instances = vec![Vec::new(); meshes];
    let scene = json["scene"].as_u64().unwrap_or(0) as usize;
    let Some(roots) = json["scenes"][scene]["nodes"].as_array() else {
        return (0..meshes).map(|_| vec![Mat4::IDENTITY]).collect();
    };
    let nodes = json["nodes"]
        .as_array()
        .map(Vec::as_slice)
        .unwrap_or_default();
    let mut visited = vec![false; nodes.len()];
    let mut stack: Vec<(usize, Mat4)> = roots
        .iter()
        .filter_map(Value::as_u64)
        .map(|n| (n as usize, Mat4::IDENTITY))
        .collect();
    while let Some((n, parent)) = stack.pop() {
        let Some(node) = nodes.get(n) else { continue };
        if std::mem::replace(&mut visited[n], true) {
            continue;
        }
        let world = parent * local_matrix(node);
        if let Some(list) = node["mesh"]
            .as_u64()
            .and_then(|m| instances.get_mut(m as usize))
        {
            list.push(world);
        }
        for child in node["children"].as_array().into_iter().flatten() {
            if let Some(c) = child.as_u64() {
                stack.push((c as usize, world));
            }
        }
    }
    instances
}

/// A node's own transform: its `matrix` (column-major), else translation, rotation and scale.
fn local_matrix(node: &Value) -> Mat4 {
    let numbers = |key: &str, n: usize| -> Option<Vec<f32>> {
        let list = node[key].as_array()?;
        let values: Vec<f32> = list
            .iter()
            .filter_map(|v| v.as_f64())
            .map(|v| v as f32)
            .collect();
        (values.len() == n && values.iter().all(|v| v.is_finite())).then_some(values)
    };
    if let Some(m) = numbers("matrix", 16) {
        return Mat4::from_cols_slice(&m);
    }
    let t = numbers("translation", 3).map_or(Vec3::ZERO, |v| Vec3::from_slice(&v));
    let s = numbers("scale", 3).map_or(Vec3::ONE, |v| Vec3::from_slice(&v));
    let r = numbers("rotation", 4)
        .map(|q| Quat::from_xyzw(q[0], q[1], q[2], q[3]))
        .filter(|q| q.length_squared() > 0.0)
        .map_or(Quat::IDENTITY, Quat::normalize);
    Mat4::from_scale_rotation_translation(s, r, t)
}

/// `vertex` placed by `world`: the position transformed, the normal by the inverse transpose,
/// the tangent by the matrix, both renormalised, and w flipped under a mirroring transform
/// (so that `cross(n, t) * w` stays the placed bitangent).
pub(crate) fn placed(
    vertex: &tbn::gpu::preview::Vertex,
    world: &Mat4,
) -> tbn::gpu::preview::Vertex {
    let linear = Mat3::from_mat4(*world);
    let normal_matrix = linear.inverse().transpose();
    let unit = |v: Vec3| v.try_normalize().unwrap_or(v);
    let [tx, ty, tz, w] = vertex.tangent;
    let flip = if linear.determinant() < 0.0 {
        -1.0
    } else {
        1.0
    };
    tbn::gpu::preview::Vertex {
        position: world
            .transform_point3(Vec3::from(vertex.position))
            .to_array(),
        normal: unit(normal_matrix * Vec3::from(vertex.normal)).to_array(),
        tangent: {
            let t = unit(linear * Vec3::new(tx, ty, tz));
            [t.x, t.y, t.z, w * flip]
        },
        ..*vertex
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn instances_compose_down_the_tree_of_the_default_scene() {
        let doc = json!({
            "scene": 1,
            "scenes": [{ "nodes": [2] }, { "nodes": [0, 2] }],
            "nodes": [
                { "translation": [0, 1, 0], "children": [1] },
                { "mesh": 0, "scale": [10, 10, 10] },
                { "mesh": 1, "matrix": [1,0,0,0, 0,1,0,0, 0,0,1,0, 4,1,0,1] }
            ],
            "meshes": [{}, {}, {}]
        });
        let instances = mesh_instances(&doc);
        assert_eq!(instances[0].len(), 1);
        let p = instances[0][0].transform_point3(Vec3::X);
        assert_eq!(p, Vec3::new(10.0, 1.0, 0.0));
        assert_eq!(
            instances[1][0].transform_point3(Vec3::ZERO),
            Vec3::new(4.0, 1.0, 0.0)
        );
        assert!(
            instances[2].is_empty(),
            "a mesh no node of the scene draws is not drawn"
        );
    }
}
