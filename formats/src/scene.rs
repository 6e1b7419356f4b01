//! The scene model the loaders fill and the writer reads: every input lowered to a glTF
//! document (OBJ is converted), its triangle primitives as tbn meshes, and the policy of which
//! get tangents.

use crate::error::Result;
use crate::{gltf, Compression, FileId, RawAttribute};
use serde_json::Value;
use std::path::PathBuf;
use tbn::Mesh;
use tbn::Tangents;

/// One triangle primitive to process.
#[derive(Debug, Clone)]
pub struct ScenePrimitive {
    /// Names the primitive in messages: "mesh 0 'Body' primitive 1" or "object 'Cube'".
    pub label: String,
    /// Position of the primitive in the output's `meshes[mesh_index].primitives`.
    pub mesh_index: usize,
    /// Index of the primitive in its mesh.
    pub primitive_index: usize,
    /// The math input (v-up UVs).
    pub mesh: Mesh,
    /// True when the file had no normals and the loader computed them.
    pub normals_generated: bool,
    /// Every attribute the output carries for this primitive, one element per mesh vertex
    /// (TANGENT excluded: tbn writes its own).
    pub attributes: Vec<RawAttribute>,
    /// Morph targets, each a list of attributes like `attributes`.
    pub targets: Vec<Vec<RawAttribute>>,
    /// The file's own `TANGENT` decoded (a `VEC4`), one per mesh vertex, if it has one; it may
    /// be one glTF refuses ([`ScenePrimitive::tangent_problem`] says why).
    pub tangents: Option<Vec<[f32; 4]>>,
    /// Whether the file stores a `TANGENT` (of any type) for it.
    pub has_tangents: bool,
    /// What makes the file's `TANGENT` one glTF refuses (the wrong type, a zero or non-unit
    /// vector, w not +-1), if it is: such a tangent is replaced, with a warning.
    pub tangent_problem: Option<String>,
    /// The texture coordinates the tangents follow (`TEXCOORD_n`), or `None` when the primitive
    /// has none (its `mesh.uvs` are zeros, and [`Scene::apply_tangent_policy`] leaves it without
    /// tangents).
    pub uv_source: Option<String>,
    /// Whether its material has a normal texture (core or clearcoat).
    pub normal_mapped: bool,
    /// Whether tbn computes and writes its tangents; false for OBJ objects the policy leaves
    /// without them (glTF primitives the policy skips leave [`Scene::primitives`] instead and
    /// are written untouched).
    pub compute: bool,
}

/// Which primitives get tangents ([`Scene::apply_tangent_policy`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TangentPolicy {
    /// Replace a `TANGENT` the file already has (by default it is kept: its normal maps may have
    /// been baked against it).
    pub overwrite: bool,
    /// Only primitives whose material has a normal texture.
    pub only_normal_mapped: bool,
    /// The texture coordinates the tangents follow (`TEXCOORD_n`) for every primitive, instead
    /// of the normal texture's; a primitive without that set is left without tangents.
    pub uv_set: Option<u32>,
}

/// A primitive whose geometry is that of an earlier one (the same accessors), written with the
/// earlier one's results instead of being computed again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PrimitiveCopy {
    /// Its mesh in the output's `meshes`.
    pub mesh_index: usize,
    /// Its index in that mesh.
    pub primitive_index: usize,
    /// The primitive of [`Scene::primitives`] it shares.
    pub of: usize,
}

/// A loaded file: the glTF JSON to write back (built fresh for OBJ), its binary buffers, and
/// the triangle primitives to process.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The file it was read from.
    pub path: PathBuf,
    /// The glTF document to write back, complete (built fresh for OBJ).
    pub json: Value,
    /// The document's binary buffers, in order.
    pub buffers: Vec<Vec<u8>>,
    /// The triangle primitives to process.
    pub primitives: Vec<ScenePrimitive>,
    /// Primitives that read the same accessors as one in `primitives`: written with its results.
    pub copies: Vec<PrimitiveCopy>,
    /// Things worth telling the user that are not errors.
    pub warnings: Vec<String>,
    /// Every file the scene was read from (the input, its buffers, images and MTL files), which
    /// no output may replace.
    pub reads: Vec<FileId>,
    /// How the input was meshopt-compressed, if it was: the output is written compressed the
    /// same way. `None` writes it uncompressed.
    pub compression: Option<Compression>,
}

impl Scene {
    /// The tangents of each morph target of `primitive` on the split of `base` (its computed
    /// tangents; see [`tbn::morph`]), each morphed mesh computed by `compute` (the backend
    /// that computed `base`, so that both backends give the same bits): one entry per target,
    /// `None` for a target that moves no position or normal. Also one line per target whose
    /// folds the base's split or handedness overrides. Errors are the backend's type `E` (so
    /// that a library error reaches the caller as the library's), file errors converted to it.
    pub fn target_tangents<E: From<crate::Error>>(
        &self,
        primitive: &ScenePrimitive,
        base: &Tangents,
        mut compute: impl FnMut(&Mesh, &str) -> std::result::Result<Tangents, E>,
    ) -> std::result::Result<(tbn::MorphTangents, Vec<String>), E> {
        let mut targets = Vec::with_capacity(primitive.targets.len());
        let mut lines = Vec::new();
        for k in 0..primitive.targets.len() {
            let label = format!("{} morph target {k}", primitive.label);
            let (positions, normals) = self.target_displacements(primitive, k)?;
            if positions.is_none() && normals.is_none() {
                targets.push(None);
                continue;
            }
            let zeros = vec![[0.0; 3]; primitive.mesh.vertex_count()];
            let mesh = tbn::morph::morphed_mesh(
                &primitive.mesh,
                positions.as_deref().unwrap_or(&zeros),
                normals.as_deref(),
                primitive.normals_generated,
            );
            let morphed = compute(&mesh, &label)?;
            let result = tbn::morph::displacements(base, &morphed);
            if result.split_disagreements + result.handedness_changes > 0 {
                lines.push(format!(
                    "{label}: folds the mesh: {} vertices keep the base's split and {} its w \
                     (glTF cannot displace either)",
                    result.split_disagreements, result.handedness_changes
                ));
            }
            targets.push(Some(result.displacements));
        }
        Ok((targets, lines))
    }

    /// The POSITION and NORMAL displacements of morph target `k` of `primitive` as float
    /// vectors (quantized types decoded), each `None` when the target lacks it.
    #[allow(clippy::type_complexity)]
    pub fn target_displacements(
        &self,
        primitive: &ScenePrimitive,
        k: usize,
    ) -> Result<(Option<Vec<[f32; 3]>>, Option<Vec<[f32; 3]>>)> {
        let quantized = gltf::uses_quantization(&self.json);
        let target = &primitive.targets[k];
        let vectors = |semantic: &str| -> Result<Option<Vec<[f32; 3]>>> {
            let what = format!("{} morph target {k} {semantic}", primitive.label);
            target
                .iter()
                .find(|a| a.semantic == semantic)
                .map(|a| gltf::to_vectors::<3>(a, &what, &self.path, quantized))
                .transpose()
        };
        Ok((vectors("POSITION")?, vectors("NORMAL")?))
    }

    /// Decides, per primitive, whether tbn computes its tangents: not when the file has a
    /// `TANGENT` for it (unless `policy.overwrite`), not when it has no texture coordinates,
    /// and not without a normal texture when `policy.only_normal_mapped`. A glTF primitive
    /// left out is written as it is (with the primitives that share its accessors); an OBJ
    /// object is written without `TANGENT`. Returns one line per primitive left out, saying
    /// why; an error when the chosen UV set cannot be read as texture coordinates.
    pub fn apply_tangent_policy(&mut self, policy: &TangentPolicy) -> Result<Vec<String>> {
        let mut lines = Vec::new();
        let mut kept = Vec::new();
        let mut renumbered = Vec::new();
        // Why each primitive (by its index before this) was left out, for its copies' lines.
        let mut left_out: Vec<Option<String>> = Vec::new();
        let quantized = gltf::uses_quantization(&self.json);
        for mut primitive in std::mem::take(&mut self.primitives) {
            if let Some(set) = policy.uv_set {
                let name = format!("TEXCOORD_{set}");
                if primitive.uv_source.as_deref() != Some(name.as_str()) {
                    let attribute = primitive.attributes.iter().find(|a| a.semantic == name);
                    primitive.uv_source = match attribute {
                        Some(attribute) => {
                            let what = format!("{} {name}", primitive.label);
                            primitive.mesh.uvs =
                                gltf::texture_coordinates(attribute, &what, &self.path, quantized)?;
                            Some(name)
                        }
                        None => None,
                    };
                }
            }
            // A primitive of the input's document can stay as it is; one tbn builds (OBJ) is
            // written without tangents instead.
            let in_document = self.json["meshes"][primitive.mesh_index]["primitives"]
                [primitive.primitive_index]["attributes"]
                .as_object()
                .is_some_and(|attributes| !attributes.is_empty());
            let valid_tangents = primitive.has_tangents && primitive.tangent_problem.is_none();
            if let Some(problem) = &primitive.tangent_problem {
                lines.push(format!(
                    "{}: its TANGENT is invalid ({problem}): {}",
                    primitive.label,
                    if primitive.uv_source.is_some() {
                        "replaced"
                    } else {
                        "kept, with no texture coordinates to compute one from"
                    }
                ));
            }
            let reason = if valid_tangents && !policy.overwrite {
                Some("kept its TANGENT (--overwrite replaces it)".to_string())
            } else if primitive.uv_source.is_none() {
                Some(match policy.uv_set {
                    Some(set) => format!("no TEXCOORD_{set}: left without TANGENT"),
                    None => "no texture coordinates: left without TANGENT".to_string(),
                })
            } else if policy.only_normal_mapped && !primitive.normal_mapped {
                Some("no normal texture: left without TANGENT".to_string())
            } else {
                None
            };
            if let Some(reason) = &reason {
                lines.push(format!("{}: {reason}", primitive.label));
            }
            if reason.is_some() && in_document {
                renumbered.push(None);
                left_out.push(reason);
                continue;
            }
            left_out.push(None);
            primitive.compute = reason.is_none();
            renumbered.push(Some(kept.len()));
            kept.push(primitive);
        }
        self.primitives = kept;
        // A copy shares its primitive's fate; each one left out is named too.
        let path = self.path.display().to_string();
        self.copies.retain_mut(|copy| match renumbered[copy.of] {
            Some(of) => {
                copy.of = of;
                true
            }
            None => {
                if let Some(reason) = &left_out[copy.of] {
                    lines.push(format!(
                        "{path}: mesh {} primitive {}: {reason}",
                        copy.mesh_index, copy.primitive_index
                    ));
                }
                false
            }
        });
        Ok(lines)
    }
}

/// The normals the output's `NORMAL` holds: the file's own, with every zero or non-finite one
/// (which the math replaced, [`tbn::normals::unit_normals`]) written as its replacement.
/// Changes only the written float `NORMAL` attribute, not the mesh the math reads, so the
/// tangents keep their bits. Returns how many normals were replaced.
fn repair_written_normals(primitive: &mut ScenePrimitive) -> usize {
    let Some(normals) = &primitive.mesh.normals else {
        return 0;
    };
    let broken: Vec<usize> = (0..normals.len())
        .filter(|&v| tbn::math::normalized(glam::Vec3::from(normals[v])).is_none())
        .collect();
    let Some(attribute) = primitive
        .attributes
        .iter_mut()
        .find(|a| a.semantic == "NORMAL" && a.component_type == 5126 && a.kind == "VEC3")
    else {
        return 0;
    };
    if broken.is_empty() {
        return 0;
    }
    let mesh = &primitive.mesh;
    let unit_normals = tbn::normals::unit_normals(mesh);
    for &v in &broken {
        let n = unit_normals[v];
        let bytes: &[u8] = bytemuck::cast_slice(&n);
        attribute.data[12 * v..12 * v + 12].copy_from_slice(bytes);
    }
    broken.len()
}

/// Repairs the written normals of every primitive ([`repair_written_normals`]) and says so.
pub(crate) fn repair_scene_normals(scene: &mut Scene) {
    for primitive in &mut scene.primitives {
        let repaired = repair_written_normals(primitive);
        if repaired > 0 {
            scene.warnings.push(format!(
                "{}: {repaired} zero or unusable normal(s) written as the normal tbn used",
                primitive.label
            ));
        }
    }
}

/// A scene around one generated mesh (the demo input).
pub fn scene_from_mesh(name: &str, mesh: Mesh) -> Scene {
    let normals = mesh.normals.clone().unwrap_or_default();
    let mut attributes = vec![RawAttribute::from_floats("POSITION", &mesh.positions)];
    if !normals.is_empty() {
        attributes.push(RawAttribute::from_floats("NORMAL", &normals));
    }
    attributes.push(RawAttribute::from_floats("TEXCOORD_0", &flip_v(&mesh.uvs)));
    Scene {
        path: PathBuf::from(name),
        json: new_gltf_json(&[(name.to_string(), None)], &[]),
        buffers: Vec::new(),
        primitives: vec![ScenePrimitive {
            label: format!("mesh '{name}'"),
            mesh_index: 0,
            primitive_index: 0,
            normals_generated: mesh.normals.is_none(),
            mesh,
            attributes,
            targets: Vec::new(),
            tangents: None,
            has_tangents: false,
            tangent_problem: None,
            uv_source: Some("TEXCOORD_0".into()),
            normal_mapped: false,
            compute: true,
        }],
        copies: Vec::new(),
        warnings: Vec::new(),
        reads: Vec::new(),
        compression: None,
    }
}

/// `(u, 1 - v)`: converts between v-up (OBJ, the library) and v-down (glTF) coordinates.
pub fn flip_v(uvs: &[[f32; 2]]) -> Vec<[f32; 2]> {
    uvs.iter().map(|&[u, v]| [u, 1.0 - v]).collect()
}

/// A minimal glTF document with one node and one mesh (one primitive, attributes left for the
/// writer) per entry of `meshes` (name, material index), and materials by name.
pub(crate) fn new_gltf_json(meshes: &[(String, Option<usize>)], materials: &[Value]) -> Value {
    let nodes: Vec<Value> = meshes
        .iter()
        .enumerate()
        .map(|(i, (name, _))| serde_json::json!({ "mesh": i, "name": name }))
        .collect();
    let mesh_values: Vec<Value> = meshes
        .iter()
        .map(|(name, material)| {
            let mut primitive = serde_json::json!({ "attributes": {}, "mode": 4 });
            if let Some(m) = material {
                primitive["material"] = (*m).into();
            }
            serde_json::json!({ "name": name, "primitives": [primitive] })
        })
        .collect();
    let mut json = serde_json::json!({
        "asset": { "version": "2.0", "generator": concat!("tbn ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [ { "nodes": (0..meshes.len()).collect::<Vec<_>>() } ],
        "nodes": nodes,
        "meshes": mesh_values,
    });
    if !materials.is_empty() {
        json["materials"] = Value::Array(materials.to_vec());
    }
    json
}
