//! Loading a glTF file: buffers (GLB chunk, files confined to the input's folder, data uris),
//! then each triangle primitive as a [`Mesh`] plus the attributes carried along.

use super::accessors::{
    get_usize, texture_coordinates, to_vectors, triangle_indices, uses_quantization, Source,
};
use super::checks::{
    check_animation_references, check_extensions, check_images, check_primitive_references,
    validate, RELAXED_PROPERTIES,
};
use super::glb::{parse_glb, GLB_MAGIC};
use super::images::image_files;
use super::uri::{decode_data_uri, percent_decode};
use super::FLOAT;
use crate::error::{Error, Result};
use crate::{
    folder_of, read_capped, resolve_inside, FileId, Limits, PrimitiveCopy, RawAttribute, Scene,
    ScenePrimitive,
};
use serde_json::{Map, Value};
use std::borrow::Cow;
use std::path::Path;
use tbn::Mesh;

/// Loads a glTF or GLB file's contents; owned contents give their BIN chunk to the scene
/// without a copy.
pub(crate) fn load(path: &Path, bytes: Cow<'_, [u8]>, limits: &Limits) -> Result<Scene> {
    let (json_range, bin_range) = if bytes.starts_with(GLB_MAGIC) {
        parse_glb(path, &bytes)?
    } else {
        (0..bytes.len(), None)
    };
    let json_bytes = &bytes[json_range];
    if json_bytes.len() as u64 > limits.max_json_bytes {
        return Err(Error::format(
            path,
            format!(
                "the glTF JSON is {} bytes, over the limit of {} (raise it with --max-json-bytes)",
                json_bytes.len(),
                limits.max_json_bytes
            ),
        ));
    }
    // Common writers put a UTF-8 byte order mark before the JSON and pad a GLB's JSON chunk
    // with NULs (the specification says spaces).
    let json_bytes = json_bytes
        .strip_prefix(b"\xEF\xBB\xBF")
        .unwrap_or(json_bytes);
    let end = json_bytes
        .iter()
        .rposition(|&b| !(b == 0 || b.is_ascii_whitespace()))
        .map_or(0, |last| last + 1);
    let json: Value = serde_json::from_slice(&json_bytes[..end])
        .map_err(|e| Error::format(path, format!("invalid glTF JSON: {e}")))?;
    check_extensions(path, &json)?;
    // gltf-json's strict checks on everything but the animations, whose channels extensions
    // relax (KHR_animation_pointer's have no node): those get tbn's own reference checks, and
    // are carried through as they are.
    let strict: Map<String, Value> = json
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(key, _)| !RELAXED_PROPERTIES.contains(&key.as_str()))
        .map(|(key, value)| (key.clone(), value.clone()))
        .collect();
    check_animation_references(path, &json)?;
    check_images(path, &json)?;
    let root = <gltf::json::Root as serde::Deserialize>::deserialize(&Value::Object(strict))
        .map_err(|e| Error::format(path, format!("invalid glTF: {e}")))?;
    check_primitive_references(path, &json)?;
    validate(path, &root, &json)?;
    drop(root);
    let version = json["asset"]["version"].as_str().unwrap_or("");
    if !version.starts_with("2.") {
        return Err(Error::format(
            path,
            format!("asset.version is '{version}', tbn reads glTF 2.x"),
        ));
    }
    let bin = bin_range.map(|range| match bytes {
        Cow::Owned(mut file) => {
            file.truncate(range.end);
            file.drain(..range.start);
            file
        }
        Cow::Borrowed(file) => file[range].to_vec(),
    });
    let mut reads = image_files(path, &json);
    let mut buffers = load_buffers(path, &json, bin, limits, &mut reads)?;
    let mut json = json;
    let compression =
        crate::meshopt::decompress(path, &mut json, &mut buffers, limits.max_file_bytes)?;
    let source = Source {
        path,
        json: &json,
        buffers: &buffers,
        limits,
        zero_filled: Default::default(),
    };
    let mut primitives = Vec::new();
    let mut copies = Vec::new();
    let mut shared_geometry = std::collections::HashMap::new();
    let warnings = Vec::new();
    for (mesh_index, mesh) in json["meshes"].as_array().into_iter().flatten().enumerate() {
        for (primitive_index, primitive) in mesh["primitives"]
            .as_array()
            .into_iter()
            .flatten()
            .enumerate()
        {
            // `label` goes into messages that already start with the path.
            let label = match mesh["name"].as_str() {
                Some(name) => format!(
                    "mesh {mesh_index} '{}' primitive {primitive_index}",
                    crate::name_for_message(name)
                ),
                None => format!("mesh {mesh_index} primitive {primitive_index}"),
            };
            let mode = primitive["mode"].as_u64().unwrap_or(4);
            if mode < 4 {
                continue; // points and lines pass through untouched
            }
            // A primitive reading the same accessors as an earlier one (and the same UV set)
            // shares its results instead of being loaded, computed and written again.
            // Whether its material has a normal texture is part of the key: the policy may
            // give one of two primitives on the same accessors tangents and the other none.
            let (uv_set, normal_mapped) = tangent_uv_set(&json, primitive);
            let key = serde_json::to_string(&[
                &primitive["attributes"],
                &primitive["indices"],
                &primitive["mode"],
                &primitive["targets"],
                &uv_set.into(),
                &normal_mapped.into(),
            ])
            .unwrap_or_default();
            if let Some(&of) = shared_geometry.get(&key) {
                copies.push(PrimitiveCopy {
                    mesh_index,
                    primitive_index,
                    of,
                });
                continue;
            }
            shared_geometry.insert(key, primitives.len());
            let loaded = load_primitive(&source, primitive, &label, mode)?;
            let (uv_set, normal_mapped) = tangent_uv_set(&json, primitive);
            primitives.push(ScenePrimitive {
                has_tangents: primitive["attributes"].get("TANGENT").is_some(),
                uv_source: (!loaded.missing_uvs).then(|| format!("TEXCOORD_{uv_set}")),
                normal_mapped,
                compute: true,
                label: format!("{}: {label}", path.display()),
                mesh_index,
                primitive_index,
                mesh: loaded.mesh,
                normals_generated: loaded.normals_generated,
                attributes: loaded.attributes,
                targets: loaded.targets,
                tangents: loaded.tangents,
                tangent_problem: loaded.tangent_problem,
            });
        }
    }
    if primitives.is_empty() {
        return Err(Error::format(path, "the file has no triangle primitives"));
    }
    Ok(Scene {
        path: path.to_path_buf(),
        json,
        buffers,
        primitives,
        copies,
        warnings,
        reads,
        compression,
    })
}

fn load_buffers(
    path: &Path,
    json: &Value,
    mut bin: Option<Vec<u8>>,
    limits: &Limits,
    reads: &mut Vec<FileId>,
) -> Result<Vec<Vec<u8>>> {
    let folder = folder_of(path);
    let mut buffers = Vec::new();
    for (index, buffer) in json["buffers"].as_array().into_iter().flatten().enumerate() {
        let declared = get_usize(buffer, "byteLength").unwrap_or(0);
        let what = format!("buffers[{index}]");
        let mut data = match buffer["uri"].as_str() {
            // meshopt's fallback buffer: the compressed views decode into buffers of their own.
            None if crate::meshopt::is_fallback(buffer) && !(index == 0 && bin.is_some()) => {
                buffers.push(Vec::new());
                continue;
            }
            None => match (index, if index == 0 { bin.take() } else { None }) {
                (0, Some(bin)) => bin,
                _ => {
                    return Err(Error::format(
                        path,
                        format!("{what} has no uri and there is no GLB BIN chunk for it"),
                    ))
                }
            },
            Some(uri) if uri.starts_with("data:") => decode_data_uri(uri).ok_or_else(|| {
                Error::format(
                    path,
                    format!("{what}: malformed data: uri (only base64 is supported)"),
                )
            })?,
            Some(uri) => {
                let decoded = percent_decode(uri).ok_or_else(|| {
                    Error::format(
                        path,
                        format!(
                            "{what}: uri '{}' is not valid percent-encoded UTF-8",
                            crate::name_for_message(uri)
                        ),
                    )
                })?;
                let file = resolve_inside(&folder, &decoded, path, &what)?;
                let (bytes, id) = read_capped(&file, limits.max_file_bytes)?;
                reads.push(id);
                bytes
            }
        };
        if data.len() < declared {
            return Err(Error::format(
                path,
                format!(
                    "{what}: byteLength is {declared} but the data has {} bytes",
                    data.len()
                ),
            ));
        }
        data.truncate(declared);
        buffers.push(data);
    }
    Ok(buffers)
}

/// The UV set a primitive's tangents follow, and whether its material has a normal texture:
/// the normal texture's `texCoord`, else the clearcoat normal texture's
/// (KHR_materials_clearcoat), else 0.
fn tangent_uv_set(json: &Value, primitive: &Value) -> (u64, bool) {
    let material = primitive["material"]
        .as_u64()
        .and_then(|m| json["materials"].get(m as usize));
    let textures = material.map(|m| {
        [
            &m["normalTexture"],
            &m["extensions"]["KHR_materials_clearcoat"]["clearcoatNormalTexture"],
        ]
    });
    let normal_texture = textures
        .into_iter()
        .flatten()
        .find(|texture| texture.is_object());
    (
        normal_texture
            .and_then(|t| t["texCoord"].as_u64())
            .unwrap_or(0),
        normal_texture.is_some(),
    )
}

struct LoadedPrimitive {
    mesh: Mesh,
    tangents: Option<Vec<[f32; 4]>>,
    tangent_problem: Option<String>,
    normals_generated: bool,
    missing_uvs: bool,
    attributes: Vec<RawAttribute>,
    targets: Vec<Vec<RawAttribute>>,
}

/// A `TANGENT` decoded (when it is a `VEC4` tbn can read), and what makes it one glTF refuses,
/// if anything: not float `VEC4` or (KHR_mesh_quantization) normalized signed byte or short;
/// xyz not of unit length within the validator's 0.00674; w not exactly +1 or -1; not finite.
/// `compare` reads the values of an invalid one too.
fn authored_tangents(
    attribute: &RawAttribute,
    path: &Path,
) -> (Option<Vec<[f32; 4]>>, Option<String>) {
    if attribute.kind != "VEC4" {
        return (None, Some(format!("it is {}, not VEC4", attribute.kind)));
    }
    let decoded = to_vectors::<4>(attribute, "TANGENT", path, true).ok();
    let type_problem = (!(attribute.component_type == FLOAT
        || attribute.normalized && matches!(attribute.component_type, 5120 | 5122)))
    .then(|| {
        format!(
            "componentType {}{} is not float or normalized signed byte or short",
            attribute.component_type,
            if attribute.normalized {
                " normalized"
            } else {
                ""
            }
        )
    });
    let value_problem = decoded.as_ref().and_then(|tangents| {
        tangents
            .iter()
            .enumerate()
            .find_map(|(v, t)| crate::tangent_problem(t).map(|why| format!("vertex {v} {why}")))
    });
    let problem = type_problem.or(value_problem);
    if decoded.is_none() && problem.is_none() {
        return (None, Some("it cannot be read".into()));
    }
    (decoded, problem)
}

/// The vertices `indices` name, ascending, when some of the `count` are not named (`None`
/// when every one is).
fn drawn_vertices(indices: &[u32], count: usize) -> Option<Vec<u32>> {
    let mut drawn = vec![false; count];
    for &i in indices {
        drawn[i as usize] = true;
    }
    if drawn.iter().all(|&d| d) {
        return None;
    }
    Some((0..count as u32).filter(|&v| drawn[v as usize]).collect())
}

/// A primitive's geometry as loaded: its mesh, authored tangents, attributes and morph targets.
type Geometry = (
    Mesh,
    Option<Vec<[f32; 4]>>,
    Vec<RawAttribute>,
    Vec<Vec<RawAttribute>>,
);

/// A primitive's mesh, authored tangents, attributes and morph targets on the vertices `kept`
/// alone (every index renumbered; sparse attributes stay sparse).
fn compact(
    mut mesh: Mesh,
    tangents: Option<Vec<[f32; 4]>>,
    attributes: Vec<RawAttribute>,
    targets: Vec<Vec<RawAttribute>>,
    kept: &[u32],
) -> Geometry {
    let mut renumbered = vec![u32::MAX; mesh.vertex_count()];
    for (new, &old) in kept.iter().enumerate() {
        renumbered[old as usize] = new as u32;
    }
    for index in &mut mesh.indices {
        *index = renumbered[*index as usize];
    }
    fn pick<T: Copy>(items: &[T], kept: &[u32]) -> Vec<T> {
        kept.iter().map(|&v| items[v as usize]).collect()
    }
    mesh.positions = pick(&mesh.positions, kept);
    mesh.uvs = pick(&mesh.uvs, kept);
    mesh.normals = mesh.normals.as_deref().map(|n| pick(n, kept));
    let gather = |list: Vec<RawAttribute>| -> Vec<RawAttribute> {
        list.iter().map(|a| a.gathered(kept)).collect()
    };
    (
        mesh,
        tangents.as_deref().map(|t| pick(t, kept)),
        gather(attributes),
        targets.into_iter().map(gather).collect(),
    )
}

fn load_primitive(
    source: &Source,
    primitive: &Value,
    label: &str,
    mode: u64,
) -> Result<LoadedPrimitive> {
    let path = source.path;
    if mode > 6 {
        return Err(Error::format(path, format!("{label}: unknown mode {mode}")));
    }
    let Some(attribute_map) = primitive["attributes"].as_object() else {
        return Err(Error::format(path, format!("{label}: no attributes")));
    };
    let read_all = |map: &Map<String, Value>, prefix: &str| -> Result<Vec<RawAttribute>> {
        map.iter()
            .map(|(semantic, index)| {
                let index = index.as_u64().map(|i| i as usize).unwrap_or(usize::MAX);
                source.raw_attribute(semantic, index, &format!("{label} {prefix}{semantic}"))
            })
            .collect()
    };
    let mut attributes = read_all(attribute_map, "")?;
    // The file's own tangents, float or (KHR_mesh_quantization) normalized integers: kept only
    // when glTF accepts them, otherwise what is wrong with them.
    let (tangents, tangent_problem) = match attributes.iter().find(|a| a.semantic == "TANGENT") {
        Some(a) => authored_tangents(a, source.path),
        None => (None, None),
    };
    attributes.retain(|a| a.semantic != "TANGENT");
    if let Some(normal) = attributes.iter().find(|a| a.semantic == "NORMAL") {
        if !(normal.component_type == FLOAT
            || normal.normalized && matches!(normal.component_type, 5120 | 5122))
        {
            return Err(Error::format(
                path,
                format!(
                    "{label} NORMAL: componentType {}{} is not allowed for normals (float, or with \
                     KHR_mesh_quantization normalized signed byte or short)",
                    normal.component_type,
                    if normal.normalized { " normalized" } else { "" }
                ),
            ));
        }
    }
    let position = attributes
        .iter()
        .find(|a| a.semantic == "POSITION")
        .ok_or_else(|| Error::format(path, format!("{label}: no POSITION attribute")))?;
    let vertex_count = position.count();
    let mut targets = Vec::new();
    for (t, target) in primitive["targets"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
    {
        let map = target.as_object().ok_or_else(|| {
            Error::format(path, format!("{label}: targets[{t}] is not an object"))
        })?;
        targets.push(read_all(map, &format!("targets[{t}]."))?);
    }
    for attribute in attributes.iter().chain(targets.iter().flatten()) {
        if attribute.count() != vertex_count {
            return Err(Error::InvalidMesh {
                context: format!("{}: {label}", path.display()),
                problem: tbn::MeshProblem::CountMismatch {
                    attribute: attribute.semantic.clone(),
                    expected: vertex_count,
                    found: attribute.count(),
                },
            });
        }
    }
    let list: Vec<u32> = match primitive["indices"].as_u64() {
        Some(index) => {
            let what = format!("{label} indices");
            let data = source.accessor(index as usize, &what)?;
            if data.kind != "SCALAR" {
                return Err(Error::format(
                    path,
                    format!("{what}: type {} where SCALAR is required", data.kind),
                ));
            }
            match data.component_type {
                5121 => data.bytes.iter().map(|&b| b as u32).collect(),
                5123 => bytemuck::pod_collect_to_vec::<u8, u16>(&data.bytes)
                    .into_iter()
                    .map(u32::from)
                    .collect(),
                5125 => bytemuck::pod_collect_to_vec(&data.bytes),
                other => {
                    return Err(Error::format(
                        path,
                        format!("{what}: componentType {other} is not an index type"),
                    ))
                }
            }
        }
        None => (0..vertex_count as u32).collect(),
    };
    if mode == 4 && list.len() % 3 != 0 {
        return Err(Error::InvalidMesh {
            context: format!("{}: {label}", path.display()),
            problem: tbn::MeshProblem::IndexCountNotMultipleOf3(list.len()),
        });
    }
    if mode != 4 {
        // A strip or fan of n indices becomes 3 (n - 2) of them.
        let listed = list.len().saturating_sub(2).saturating_mul(3);
        if listed > source.limits.max_elements {
            return Err(Error::InvalidMesh {
                context: format!("{}: {label}", path.display()),
                problem: tbn::MeshProblem::TooLarge {
                    count: listed,
                    limit: source.limits.max_elements,
                },
            });
        }
        tbn::ensure_memory(
            listed.saturating_mul(4),
            &format!("{}: {label}: the strip or fan as triangles", path.display()),
        )?;
    }
    let indices = triangle_indices(mode, list);

    let (uv_set, _) = tangent_uv_set(source.json, primitive);
    let uv_name = format!("TEXCOORD_{uv_set}");
    let quantized = uses_quantization(source.json);
    let uv_attribute = attributes.iter().find(|a| a.semantic == uv_name);
    let missing_uvs = uv_attribute.is_none();
    let mesh = Mesh {
        positions: to_vectors(position, &format!("{label} POSITION"), path, quantized)?,
        uvs: match uv_attribute {
            Some(a) => texture_coordinates(a, &format!("{label} {uv_name}"), path, quantized)?,
            None => vec![[0.0, 0.0]; vertex_count],
        },
        normals: attributes
            .iter()
            .find(|a| a.semantic == "NORMAL")
            .map(|a| to_vectors(a, &format!("{label} NORMAL"), path, quantized))
            .transpose()?,
        indices,
    };
    mesh.validate().map_err(|problem| Error::InvalidMesh {
        context: format!("{}: {label}", path.display()),
        problem,
    })?;
    if tangents
        .as_ref()
        .is_some_and(|t| t.len() != mesh.vertex_count())
    {
        return Err(Error::InvalidMesh {
            context: format!("{}: {label}", path.display()),
            problem: tbn::MeshProblem::CountMismatch {
                attribute: "TANGENT".into(),
                expected: mesh.vertex_count(),
                found: tangents.as_ref().map_or(0, Vec::len),
            },
        });
    }
    // A primitive that draws only some of its accessors' vertices (one vertex buffer shared by
    // a mesh's primitives, as UniGLTF writes) keeps only those: its output holds the vertices
    // it draws (plus splits), not a copy of all of them.
    let (mesh, tangents, attributes, targets) =
        match drawn_vertices(&mesh.indices, mesh.vertex_count()) {
            Some(kept) => compact(mesh, tangents, attributes, targets, &kept),
            None => (mesh, tangents, attributes, targets),
        };
    let loaded = LoadedPrimitive {
        normals_generated: mesh.normals.is_none(),
        tangents,
        tangent_problem,
        mesh,
        missing_uvs,
        attributes,
        targets,
    };
    Ok(if loaded.normals_generated {
        with_flat_normals(loaded)
    } else {
        loaded
    })
}

/// The glTF rule for a primitive without normals: flat normals, so every corner becomes its
/// own vertex (all attributes and targets follow).
fn with_flat_normals(loaded: LoadedPrimitive) -> LoadedPrimitive {
    let corners = &loaded.mesh.indices;
    let gather = |a: &RawAttribute| a.gathered(corners);
    let normals: Vec<[f32; 3]> = corners
        .chunks_exact(3)
        .flat_map(|tri| {
            let p = [0, 1, 2].map(|k| glam::Vec3::from(loaded.mesh.positions[tri[k] as usize]));
            let n = (p[1] - p[0])
                .cross(p[2] - p[0])
                .try_normalize()
                .unwrap_or(glam::Vec3::Z);
            [n.to_array(); 3]
        })
        .collect();
    let mut attributes: Vec<RawAttribute> = loaded.attributes.iter().map(gather).collect();
    attributes.push(RawAttribute::from_floats("NORMAL", &normals));
    let mesh = Mesh {
        positions: corners
            .iter()
            .map(|&v| loaded.mesh.positions[v as usize])
            .collect(),
        uvs: corners
            .iter()
            .map(|&v| loaded.mesh.uvs[v as usize])
            .collect(),
        normals: Some(normals),
        indices: (0..corners.len() as u32).collect(),
    };
    let tangents = loaded
        .tangents
        .as_ref()
        .map(|t| corners.iter().map(|&v| t[v as usize]).collect());
    LoadedPrimitive {
        mesh,
        tangents,
        attributes,
        targets: loaded
            .targets
            .iter()
            .map(|target| target.iter().map(gather).collect())
            .collect(),
        ..loaded
    }
}
