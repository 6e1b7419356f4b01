//! The OBJ loader (through tobj): one primitive per object/group, quads split along the shorter
//! UV diagonal, n-gons fanned, missing normals made smooth, MTL files read only from the input's
//! folder, and every tobj panic turned into an error.

use super::{
    folder_of, new_gltf_json, read_capped, resolve_inside, Limits, RawAttribute, Scene,
    ScenePrimitive,
};
use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::Path;
use tbn::normals::smooth_normals;
use tbn::Mesh;
use tbn::MeshProblem;

const MISSING: u32 = u32::MAX;

pub(super) fn load(path: &Path, bytes: &[u8], limits: &Limits) -> Result<Scene> {
    let folder = folder_of(path);
    let options = tobj::LoadOptions {
        single_index: false,
        triangulate: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let mut warnings = Vec::new();
    // A missing MTL file is common and harmless (warning); one outside the folder, not a regular
    // file, too large or malformed is an error.
    let mtl_warnings = std::cell::RefCell::new(Vec::new());
    let mtl_error: std::cell::RefCell<Option<Error>> = Default::default();
    let reads = std::cell::RefCell::new(Vec::new());
    let scanned = scan(path, bytes)?;
    if scanned.latin1 {
        warnings.push(
            "the OBJ file is not UTF-8: read as Latin-1 (ISO 8859-1), names converted to UTF-8"
                .to_string(),
        );
    }
    let text = &scanned.text;
    let parsed = super::guarded(|| {
        tobj::load_obj_buf(&mut text.as_bytes(), &options, |mtl: &Path| {
            // Writers separate `mtllib` from its name with tabs too, and some leave it empty.
            let raw = mtl.to_string_lossy();
            let raw = raw.trim_matches(|c: char| c.is_ascii_whitespace());
            let reference = super::name_for_message(raw);
            if raw.is_empty() {
                mtl_warnings
                    .borrow_mut()
                    .push("an mtllib line names no file; ignored".to_string());
                return Err(tobj::LoadError::OpenFileFailed);
            }
            let loaded = resolve_inside(&folder, raw, path, "mtllib")
                .and_then(|mtl_path| read_capped(&mtl_path, limits.max_file_bytes));
            let text = match loaded {
                Ok((text, id)) => {
                    reads.borrow_mut().push(id);
                    text
                }
                Err(Error::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => {
                    mtl_warnings
                        .borrow_mut()
                        .push(format!("mtllib '{reference}' not found; materials ignored"));
                    return Err(tobj::LoadError::OpenFileFailed);
                }
                Err(e) => {
                    mtl_error.borrow_mut().get_or_insert(e);
                    return Err(tobj::LoadError::OpenFileFailed);
                }
            };
            let (text, latin1) = utf8_or_latin1(&text);
            if latin1 {
                mtl_warnings.borrow_mut().push(format!(
                    "mtllib '{reference}' is not UTF-8: read as Latin-1 (ISO 8859-1), names converted to UTF-8"
                ));
            }
            match super::guarded(|| tobj::load_mtl_buf(&mut text.as_bytes())) {
                Ok(Ok(materials)) => Ok(materials),
                Ok(Err(e)) => {
                    mtl_error.borrow_mut().get_or_insert(Error::format(
                        path,
                        format!("mtllib '{reference}': malformed MTL: {e}"),
                    ));
                    Err(e)
                }
                Err(panic) => {
                    mtl_error.borrow_mut().get_or_insert(Error::format(
                        path,
                        format!("mtllib '{reference}': malformed MTL ({panic})"),
                    ));
                    Err(tobj::LoadError::MaterialParseError)
                }
            }
        })
    })
    .map_err(|panic| Error::format(path, format!("malformed OBJ ({panic})")))?;
    if let Some(error) = mtl_error.into_inner() {
        return Err(error);
    }
    let (models, materials) =
        parsed.map_err(|e| Error::format(path, format!("malformed OBJ: {e}")))?;
    warnings.extend(mtl_warnings.into_inner());
    let materials = materials.unwrap_or_default();
    if models.is_empty() {
        return Err(Error::format(path, "the OBJ file has no faces"));
    }

    let gltf_materials =
        crate::obj_materials::gltf_materials(path, &folder, &materials, &mut warnings)?;
    let mut entries = Vec::new();
    let mut primitives = Vec::new();
    for model in &models {
        let name = super::name_for_message(&model.name);
        let label = format!("{}: object '{name}'", path.display());
        let built = build_primitive(&model.mesh, limits).map_err(|problem| Error::InvalidMesh {
            context: label.clone(),
            problem,
        })?;
        let Some((mut mesh, normals_generated, colors)) = built else {
            warnings.push(format!("object '{name}' has no faces; skipped"));
            continue;
        };
        // glTF requires unit normals: `vn` lines of another length are written normalised (as
        // the math uses them); zero ones are repaired by the math and written as it used them.
        let rescaled = normalize_normals(mesh.normals.as_mut().into_iter().flatten());
        if rescaled > 0 {
            warnings.push(format!(
                "object '{name}': {rescaled} normals were not unit length: written normalised"
            ));
        }
        // Checked here, not only by the math: an object that gets no tangents is still written.
        mesh.validate().map_err(|problem| Error::InvalidMesh {
            context: label.clone(),
            problem,
        })?;
        let material = model.mesh.material_id.filter(|&m| m < materials.len());
        entries.push((model.name.clone(), material));
        let with_uvs = has_uvs(&model.mesh);
        let mut attributes = vec![
            RawAttribute::from_floats("POSITION", &mesh.positions),
            RawAttribute::from_floats("NORMAL", mesh.normals.as_deref().unwrap_or_default()),
        ];
        if with_uvs {
            attributes.push(RawAttribute::from_floats(
                "TEXCOORD_0",
                &super::flip_v(&mesh.uvs),
            ));
        }
        if let Some(mut colors) = colors {
            if let Some((vertex, value)) = colors
                .iter()
                .enumerate()
                .find_map(|(v, c)| c.iter().find(|x| !x.is_finite()).map(|&x| (v, x)))
            {
                return Err(Error::InvalidMesh {
                    context: label,
                    problem: MeshProblem::NonFinite {
                        attribute: "COLOR_0",
                        vertex,
                        value,
                    },
                });
            }
            let mut clamped = 0usize;
            for channel in colors.iter_mut().flatten() {
                if !(0.0..=1.0).contains(channel) {
                    *channel = channel.clamp(0.0, 1.0);
                    clamped += 1;
                }
            }
            if clamped > 0 {
                warnings.push(format!(
                    "object '{name}': {clamped} vertex colour channel(s) outside [0, 1] clamped"
                ));
            }
            attributes.push(RawAttribute::from_floats("COLOR_0", &colors));
        }
        primitives.push(ScenePrimitive {
            label,
            mesh_index: entries.len() - 1,
            primitive_index: 0,
            mesh,
            normals_generated,
            attributes,
            targets: Vec::new(),
            tangents: None,
            has_tangents: false,
            tangent_problem: None,
            uv_source: with_uvs.then(|| "TEXCOORD_0".to_string()),
            normal_mapped: material.is_some_and(|m| gltf_materials.normal_mapped[m]),
            compute: true,
        });
    }
    if primitives.is_empty() {
        return Err(Error::format(path, "the OBJ file has no faces"));
    }
    let mut json = new_gltf_json(&entries, &gltf_materials.materials);
    if !gltf_materials.images.is_empty() {
        json["images"] = serde_json::Value::Array(gltf_materials.images);
        json["textures"] = serde_json::Value::Array(gltf_materials.textures);
    }
    let buffers = match lines_and_points(path, &scanned, &mut json)? {
        Some(buffer) => vec![buffer],
        None => Vec::new(),
    };
    Ok(Scene {
        path: path.to_path_buf(),
        json,
        buffers,
        primitives,
        copies: Vec::new(),
        warnings,
        reads: reads.into_inner(),
        compression: None,
    })
}

/// Whether every corner of the object names a texture coordinate.
fn has_uvs(source: &tobj::Mesh) -> bool {
    source.texcoord_indices.len() == source.indices.len() && !source.texcoords.is_empty()
}

/// Turns one tobj mesh (separate position, texcoord and normal indices; polygons untriangulated)
/// into a [`Mesh`] with one vertex per distinct (position, texcoord, normal) triple. Returns the
/// mesh, whether normals were computed, and the vertex colours if the file has them.
#[allow(clippy::type_complexity)]
fn build_primitive(
    source: &tobj::Mesh,
    limits: &Limits,
) -> Result<Option<(Mesh, bool, Option<Vec<[f32; 3]>>)>, MeshProblem> {
    let corner_count = source.indices.len();
    if corner_count > limits.max_elements {
        return Err(MeshProblem::TooLarge {
            count: corner_count,
            limit: limits.max_elements,
        });
    }
    let has_uv = has_uvs(source);
    let has_normals = source.normal_indices.len() == corner_count && !source.normals.is_empty();
    let position =
        |i: u32| -> Result<[f32; 3], MeshProblem> { fetch(&source.positions, i, corner_count) };
    let uv_of = |c: usize| -> Result<[f32; 2], MeshProblem> {
        if has_uv {
            fetch(&source.texcoords, source.texcoord_indices[c], corner_count)
        } else {
            Ok([0.0, 0.0])
        }
    };

    // Triangulate into corner triples (indices into the tobj corner arrays).
    let mut triangles: Vec<[usize; 3]> = Vec::with_capacity(corner_count);
    let mut base = 0usize;
    let arities: Vec<u32> = if source.face_arities.is_empty() {
        vec![3; corner_count / 3]
    } else {
        source.face_arities.clone()
    };
    for arity in arities {
        let k = arity as usize;
        if k < 3 {
            base += k;
            continue;
        }
        if base + k > corner_count {
            return Err(MeshProblem::IndexCountNotMultipleOf3(corner_count));
        }
        if k == 4 {
            let uv = [0, 1, 2, 3].map(|j| uv_of(base + j));
            let pos = [0, 1, 2, 3].map(|j| position(source.indices[base + j]));
            let (uv, pos) = (collect4(uv)?, collect4(pos)?);
            let diagonal_02 = shorter_diagonal_is_02(&uv, &pos);
            let c = [base, base + 1, base + 2, base + 3];
            if diagonal_02 {
                triangles.push([c[0], c[1], c[2]]);
                triangles.push([c[0], c[2], c[3]]);
            } else {
                triangles.push([c[0], c[1], c[3]]);
                triangles.push([c[1], c[2], c[3]]);
            }
        } else {
            for j in 1..k - 1 {
                triangles.push([base, base + j, base + j + 1]);
            }
        }
        base += k;
    }
    if triangles.is_empty() {
        return Ok(None);
    }

    // Weld corners by (position, texcoord, normal) index.
    let mut vertex_of: HashMap<(u32, u32, u32), u32> = HashMap::new();
    let mut mesh = Mesh::default();
    let mut position_index = Vec::new();
    let mut normals = Vec::new();
    let mut colors = Vec::new();
    let has_colors =
        source.vertex_color.len() == source.positions.len() && !source.vertex_color.is_empty();
    for triangle in &triangles {
        for &c in triangle {
            let p = source.indices[c];
            let key = (
                p,
                if has_uv {
                    source.texcoord_indices[c]
                } else {
                    MISSING
                },
                if has_normals {
                    source.normal_indices[c]
                } else {
                    MISSING
                },
            );
            let next = mesh.positions.len() as u32;
            let v = *vertex_of.entry(key).or_insert(next);
            if v == next {
                mesh.positions.push(position(p)?);
                mesh.uvs.push(uv_of(c)?);
                if has_normals {
                    normals.push(fetch(&source.normals, key.2, corner_count)?);
                }
                if has_colors {
                    colors.push(fetch(&source.vertex_color, p, corner_count)?);
                }
                position_index.push(p);
            }
            mesh.indices.push(v);
        }
    }
    let normals_generated = !has_normals;
    if has_normals {
        mesh.normals = Some(normals);
    } else {
        // Smooth across UV seams: average per OBJ position, then hand to every vertex using it.
        let position_triangles: Vec<u32> = mesh
            .indices
            .iter()
            .map(|&v| position_index[v as usize])
            .collect();
        let per_position = smooth_normals_sparse(&source.positions, &position_triangles);
        mesh.normals = Some(
            position_index
                .iter()
                .map(|&p| per_position[p as usize])
                .collect(),
        );
    }
    Ok(Some((
        mesh,
        normals_generated,
        has_colors.then_some(colors),
    )))
}

fn smooth_normals_sparse(flat_positions: &[f32], indices: &[u32]) -> Vec<[f32; 3]> {
    let positions: Vec<[f32; 3]> = flat_positions
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    smooth_normals(tbn::Strided::from_slice(&positions), indices)
}

fn collect4<T: Copy, E>(items: [Result<T, E>; 4]) -> Result<[T; 4], E> {
    let [a, b, c, d] = items;
    Ok([a?, b?, c?, d?])
}

/// MikkTSpace's quad rule: split along the shorter diagonal in UV space, then in position space
/// on a tie, else along 0-2.
fn shorter_diagonal_is_02(uv: &[[f32; 2]; 4], pos: &[[f32; 3]; 4]) -> bool {
    let d2 = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
    let (uv02, uv13) = (d2(&uv[0], &uv[2]), d2(&uv[1], &uv[3]));
    if uv02 != uv13 {
        return uv02 < uv13;
    }
    d2(&pos[0], &pos[2]) <= d2(&pos[1], &pos[3])
}

/// Element `index` of a flat array of `N`-vectors, or an error naming the corner.
fn fetch<const N: usize>(
    flat: &[f32],
    index: u32,
    vertex_count: usize,
) -> Result<[f32; N], MeshProblem> {
    let start = index as usize * N;
    flat.get(start..start + N)
        .map(|s| std::array::from_fn(|k| s[k]))
        .ok_or(MeshProblem::IndexOutOfRange {
            position: start,
            value: index,
            vertex_count: vertex_count.max(flat.len() / N),
        })
}

/// What the scan before tobj found: the text to give it (line ends made `\n`, `l` and `p`
/// lines taken out, since tobj reads a 3-vertex `l` as a triangle) and the lines and points
/// (position indices, 0-based), which pass through as glTF line and point primitives.
struct Scanned {
    text: String,
    /// Whether the file was not UTF-8 and was read as Latin-1.
    latin1: bool,
    lines: Vec<[u32; 2]>,
    points: Vec<u32>,
    /// Every `v` line's position (zeros where it does not parse: tobj reports that).
    positions: Vec<[f32; 3]>,
}

/// Checks every face, line and point index as written (tobj keeps them in 32 bits and wraps
/// larger ones silently) and separates the lines and points.
/// Normalises every normal whose length is off 1 by more than 1e-6 (others keep their bits);
/// returns how many changed. Zero and non-finite normals are left for the math to repair.
fn normalize_normals<'a>(normals: impl Iterator<Item = &'a mut [f32; 3]>) -> usize {
    let mut changed = 0;
    for n in normals {
        let v = glam::Vec3::from(*n);
        if (v.length() - 1.0).abs() > 1e-6 {
            if let Some(unit) = tbn::math::normalized(v) {
                *n = unit.to_array();
                changed += 1;
            }
        }
    }
    changed
}

/// `bytes` as text: UTF-8 when they are, otherwise Latin-1 (ISO 8859-1, byte `b` is U+00bb),
/// and whether they were read as Latin-1.
fn utf8_or_latin1(bytes: &[u8]) -> (std::borrow::Cow<'_, str>, bool) {
    match std::str::from_utf8(bytes) {
        Ok(text) => (std::borrow::Cow::Borrowed(text), false),
        Err(_) => (
            std::borrow::Cow::Owned(bytes.iter().map(|&b| b as char).collect()),
            true,
        ),
    }
}

fn scan(path: &Path, bytes: &[u8]) -> Result<Scanned> {
    // tobj reads UTF-8 lines: a file in another encoding is read as Latin-1 (every byte is a
    // character there), so its names reach the glTF converted rather than as U+FFFD.
    let (lossy, latin1) = utf8_or_latin1(bytes);
    // Old Mac files end lines with CR alone.
    let normalized = if lossy.contains('\r') {
        lossy.replace("\r\n", "\n").replace('\r', "\n")
    } else {
        lossy.into_owned()
    };
    let mut text = String::with_capacity(normalized.len());
    let (mut lines, mut points) = (Vec::new(), Vec::new());
    let mut counts = [0u64; 3]; // v, vt, vn
    for (number, line) in normalized.split_inclusive('\n').enumerate() {
        let mut words = line.split_whitespace();
        let keyword = words.next().unwrap_or("");
        match keyword {
            "v" => counts[0] += 1,
            "vt" => counts[1] += 1,
            "vn" => counts[2] += 1,
            "f" | "l" | "p" => {
                let mut positions = Vec::new();
                for word in words {
                    for (kind, part) in word.split('/').enumerate().take(3) {
                        if part.is_empty() {
                            continue;
                        }
                        let bad = || {
                            Error::format(
                                path,
                                format!(
                                    "malformed OBJ: line {}: index '{}' names no {}",
                                    number + 1,
                                    super::name_for_message(part),
                                    ["vertex", "texture coordinate", "normal"][kind]
                                ),
                            )
                        };
                        let value: i64 = part.parse().map_err(|_| bad())?;
                        let resolved = if value < 0 {
                            counts[kind]
                                .checked_sub(value.unsigned_abs())
                                .ok_or_else(bad)?
                        } else {
                            (value as u64).checked_sub(1).ok_or_else(bad)?
                        };
                        if resolved >= u32::MAX as u64 {
                            return Err(bad());
                        }
                        if kind == 0 {
                            positions.push(resolved as u32);
                        }
                    }
                }
                match keyword {
                    "l" => lines.extend(positions.windows(2).map(|w| [w[0], w[1]])),
                    "p" => points.extend(positions),
                    _ => {}
                }
                if keyword != "f" {
                    text.push('\n');
                    continue;
                }
            }
            _ => {}
        }
        text.push_str(line);
    }
    // Positions are read here only for files with lines or points (tobj reads the rest).
    let positions = if lines.is_empty() && points.is_empty() {
        Vec::new()
    } else {
        text.lines()
            .filter_map(|line| {
                let rest = line.trim_start().strip_prefix('v')?;
                rest.starts_with(|c: char| c.is_ascii_whitespace())
                    .then_some(rest)
            })
            .map(|rest| {
                let mut xyz = [0.0f32; 3];
                for (slot, word) in xyz.iter_mut().zip(rest.split_whitespace()) {
                    *slot = word.parse().unwrap_or(0.0);
                }
                xyz
            })
            .collect()
    };
    Ok(Scanned {
        latin1,
        text,
        lines,
        points,
        positions,
    })
}

/// Adds the file's lines and points to `json` as one mesh with a line primitive and a point
/// primitive (positions only), returning the buffer their accessors read; `None` without any.
fn lines_and_points(
    path: &Path,
    scanned: &Scanned,
    json: &mut serde_json::Value,
) -> Result<Option<Vec<u8>>> {
    use serde_json::json;
    if scanned.lines.is_empty() && scanned.points.is_empty() {
        return Ok(None);
    }
    let mut buffer = Vec::new();
    let mut accessors = Vec::new();
    let mut views = Vec::new();
    let mut primitives = Vec::new();
    let parts: [(u32, Vec<u32>); 2] = [
        (1, scanned.lines.iter().flatten().copied().collect()),
        (0, scanned.points.clone()),
    ];
    for (mode, corners) in parts {
        if corners.is_empty() {
            continue;
        }
        // The positions these corners use, in first-use order, and the corners renumbered.
        let mut renumbered = HashMap::new();
        let mut used = Vec::new();
        let mut indices = Vec::with_capacity(corners.len());
        for &p in &corners {
            let next = used.len() as u32;
            let position = *scanned.positions.get(p as usize).ok_or_else(|| {
                Error::format(
                    path,
                    format!(
                        "a line or point names vertex {}, which does not exist",
                        p + 1
                    ),
                )
            })?;
            if let Some(bad) = position.iter().find(|v| !v.is_finite()) {
                return Err(Error::format(
                    path,
                    format!("vertex {} of a line or point is not finite ({bad})", p + 1),
                ));
            }
            let v = *renumbered.entry(p).or_insert_with(|| {
                used.push(position);
                next
            });
            indices.push(v);
        }
        let mut view = |bytes: &[u8], target: u32| {
            views.push(json!({
                "buffer": 0, "byteOffset": buffer.len(), "byteLength": bytes.len(), "target": target
            }));
            buffer.extend_from_slice(bytes);
            views.len() - 1
        };
        let position_view = view(bytemuck::cast_slice(&used), 34962);
        let index_view = view(bytemuck::cast_slice(&indices), 34963);
        let (mut min, mut max) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for p in &used {
            for k in 0..3 {
                min[k] = min[k].min(p[k]);
                max[k] = max[k].max(p[k]);
            }
        }
        accessors.push(json!({
            "bufferView": position_view, "componentType": 5126, "count": used.len(),
            "type": "VEC3", "min": min, "max": max
        }));
        accessors.push(json!({
            "bufferView": index_view, "componentType": 5125, "count": indices.len(), "type": "SCALAR"
        }));
        primitives.push(json!({
            "attributes": { "POSITION": accessors.len() - 2 },
            "indices": accessors.len() - 1,
            "mode": mode
        }));
    }
    let meshes = json["meshes"].as_array_mut().expect("built with meshes");
    meshes.push(json!({ "name": "lines and points", "primitives": primitives }));
    let mesh = meshes.len() - 1;
    let nodes = json["nodes"].as_array_mut().expect("built with nodes");
    nodes.push(json!({ "mesh": mesh, "name": "lines and points" }));
    let node = nodes.len() - 1;
    if let Some(scene_nodes) = json["scenes"][0]["nodes"].as_array_mut() {
        scene_nodes.push(node.into());
    }
    json["accessors"] = accessors.into();
    json["bufferViews"] = views.into();
    json["buffers"] = json!([{ "byteLength": buffer.len() }]);
    Ok(Some(buffer))
}
