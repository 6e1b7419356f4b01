//! Where a glTF document places its meshes: the world matrix of every instance of each mesh in
//! the default scene (node `matrix` or TRS, composed down the node tree, and each instance of
//! EXT_mesh_gpu_instancing), for `preview`.

use glam::{Mat3, Mat4, Quat, Vec3};
use serde_json::Value;

/// For each mesh of `json`, the world matrices of the nodes of the default scene (`scene`, else
/// the first) that draw it. A document with no scene draws each mesh once, untransformed.
/// Node cycles (invalid glTF) are cut at the first repeat. `gpu_instances` gives a node's
/// EXT_mesh_gpu_instancing transforms (each applied before the node's world matrix); an empty
/// list draws the node once.
pub(crate) fn mesh_instances(
    json: &Value,
    gpu_instances: impl Fn(&Value) -> Vec<Mat4>,
) -> Vec<Vec<Mat4>> {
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
            let each = gpu_instances(node);
            if each.is_empty() {
                list.push(world);
            } else {
                list.extend(each.iter().map(|instance| world * *instance));
            }
        }
        for child in node["children"].as_array().into_iter().flatten() {
            if let Some(c) = child.as_u64() {
                stack.push((c as usize, world));
            }
        }
    }
    instances
}

/// The EXT_mesh_gpu_instancing transforms of `node`, read by `vectors` (accessor index and
/// component count to vectors, `None` when unreadable): one per instance, from its TRANSLATION,
/// ROTATION and SCALE accessors (any may be missing); empty without the extension.
pub(crate) fn gpu_instances(
    node: &Value,
    vectors: impl Fn(usize, usize) -> Option<Vec<Vec<f32>>>,
) -> Vec<Mat4> {
    let attributes = &node["extensions"]["EXT_mesh_gpu_instancing"]["attributes"];
    let read = |name: &str, n: usize| {
        attributes[name]
            .as_u64()
            .and_then(|a| vectors(a as usize, n))
    };
    let (t, r, s) = (
        read("TRANSLATION", 3),
        read("ROTATION", 4),
        read("SCALE", 3),
    );
    let count = [&t, &r, &s]
        .iter()
        .filter_map(|v| v.as_ref().map(Vec::len))
        .min()
        .unwrap_or(0);
    (0..count)
        .map(|i| {
            let translation = t.as_ref().map_or(Vec3::ZERO, |t| Vec3::from_slice(&t[i]));
            let scale = s.as_ref().map_or(Vec3::ONE, |s| Vec3::from_slice(&s[i]));
            let rotation = r
                .as_ref()
                .map(|r| Quat::from_xyzw(r[i][0], r[i][1], r[i][2], r[i][3]))
                .filter(|q| q.is_finite() && q.length_squared() > 0.0)
                .map_or(Quat::IDENTITY, Quat::normalize);
            Mat4::from_scale_rotation_translation(scale, rotation, translation)
        })
        .collect()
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
        let instances = mesh_instances(&doc, |_| Vec::new());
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

    #[test]
    fn gpu_instances_each_place_the_mesh_under_the_node() {
        let doc = json!({
            "scenes": [{ "nodes": [0] }],
            "nodes": [{ "mesh": 0, "translation": [0, 0, 5], "extensions": { "EXT_mesh_gpu_instancing": {
                "attributes": { "TRANSLATION": 0, "SCALE": 1 } } } }],
            "meshes": [{}]
        });
        let accessors = [
            vec![vec![1.0, 0.0, 0.0], vec![-1.0, 0.0, 0.0]],
            vec![vec![2.0, 2.0, 2.0], vec![1.0, 1.0, 1.0]],
        ];
        let instances = mesh_instances(&doc, |node| {
            gpu_instances(node, |a, n| {
                accessors
                    .get(a)
                    .filter(|v| v.iter().all(|e| e.len() == n))
                    .cloned()
            })
        });
        let placed: Vec<Vec3> = instances[0]
            .iter()
            .map(|m| m.transform_point3(Vec3::X))
            .collect();
        assert_eq!(placed, [Vec3::new(3.0, 0.0, 5.0), Vec3::new(0.0, 0.0, 5.0)]);
    }
}
