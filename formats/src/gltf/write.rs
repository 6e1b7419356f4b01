//! Writing the output: the input's JSON with each processed primitive's new accessors, one
//! merged buffer, as `.glb` or `.gltf` + `.bin`.

use super::assembly::Coding;
use super::assembly::{Assembly, Document, Entry, NewAccessor};
use super::compressed::{primitive_codings, PrimitiveCodings};
use super::glb::glb_header;
use super::images::embed_images;
use super::kept::{keep_input_data, plan_bin};
use super::uri::percent_encode;
use super::{ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER, FLOAT};
use crate::error::{Error, Result};
use crate::files::{write_files, Placement, Target};
use crate::{FileId, Scene, ScenePrimitive};
use serde_json::{json, Map, Value};
use std::path::Path;
use tbn::packing::TangentFormat;
use tbn::Tangents;

/// Writes `scene` with `results` (one per primitive) to `output` as `.glb` or `.gltf` (+ `.bin`
/// beside it), atomically. Returns warnings (images that could not be embedded).
/// `format` is how the TANGENTs are stored (with KHR_mesh_quantization for the integer ones).
pub fn write_gltf(
    scene: &Scene,
    results: &[Tangents],
    output: &Path,
    format: TangentFormat,
) -> Result<Vec<String>> {
    assert_eq!(
        scene.primitives.len(),
        results.len(),
        "one result per primitive"
    );
    write(scene, scene.json.clone(), results, Some(format), output)
}

/// [`write_gltf`] that consumes the scene, so its glTF document is changed in place instead of
/// copied (for documents of many primitives that copy is most of the memory).
pub fn write_gltf_consuming(
    mut scene: Scene,
    results: &[Tangents],
    output: &Path,
    format: TangentFormat,
) -> Result<Vec<String>> {
    assert_eq!(
        scene.primitives.len(),
        results.len(),
        "one result per primitive"
    );
    let json = std::mem::take(&mut scene.json);
    write(&scene, json, results, Some(format), output)
}

/// Writes `scene` as it is, without computing or adding tangents (for `tbn generate`).
pub fn write_gltf_without_tangents(scene: &Scene, output: &Path) -> Result<Vec<String>> {
    let unchanged: Vec<Tangents> = scene
        .primitives
        .iter()
        .map(|p| Tangents::unchanged(&p.mesh))
        .collect();
    write(scene, scene.json.clone(), &unchanged, None, output)
}

/// Writes `json` (the scene's document, to be changed into the output's) with the scene's data
/// and, with a `tangent_format`, the computed tangents stored that way.
pub(super) fn write(
    scene: &Scene,
    mut json: Value,
    results: &[Tangents],
    tangent_format: Option<TangentFormat>,
    output: &Path,
) -> Result<Vec<String>> {
    if let Some(format) = tangent_format.filter(|f| f.gltf_component_type().is_none()) {
        return Err(Error::Usage(format!(
            "glTF has no TANGENT type for {}: write float, snorm16 or snorm8",
            format.name()
        )));
    }
    let binary = output
        .extension()
        .map(|e| e.eq_ignore_ascii_case("glb"))
        .unwrap_or(false);
    crate::check_output(output, &scene.reads)?;
    let codings = primitive_codings(scene, &json);
    // The processed primitives get new data; their old accessors are referenced no more.
    let slots = scene
        .primitives
        .iter()
        .map(|p| (p.mesh_index, p.primitive_index))
        .chain(
            scene
                .copies
                .iter()
                .map(|c| (c.mesh_index, c.primitive_index)),
        );
    for (mesh_index, primitive_index) in slots {
        if let Some(slot) =
            json["meshes"][mesh_index]["primitives"][primitive_index].as_object_mut()
        {
            for key in ["attributes", "indices", "targets"] {
                slot.remove(key);
            }
        }
    }
    let mut assembly = keep_input_data(scene, &mut json, new_bytes(scene, results))?;
    let mut warnings = Vec::new();
    let mut quantized_tangents = false;
    embed_images(scene, &mut json, &mut assembly, &mut warnings)?;
    for ((primitive, result), codings) in scene.primitives.iter().zip(results).zip(&codings) {
        write_primitive(
            &mut json,
            &mut assembly,
            (primitive, codings),
            result,
            tangent_format,
        );
        quantized_tangents |= primitive.compute
            && tangent_format.is_some_and(|format| format != TangentFormat::Float);
    }
    if quantized_tangents {
        require_quantization(&mut json);
    }
    for copy in &scene.copies {
        let of = &scene.primitives[copy.of];
        let written = json["meshes"][of.mesh_index]["primitives"][of.primitive_index].clone();
        let slot = &mut json["meshes"][copy.mesh_index]["primitives"][copy.primitive_index];
        for key in ["attributes", "indices", "mode", "targets"] {
            if let Some(value) = written.get(key) {
                slot[key] = value.clone();
            }
        }
    }

    write_document(json, assembly, output, binary, &scene.reads, &mut warnings)?;
    Ok(warnings)
}

/// About how many bytes the processed primitives' new data takes, to size the buffer once.
fn new_bytes(scene: &Scene, results: &[Tangents]) -> usize {
    scene
        .primitives
        .iter()
        .zip(results)
        .map(|(primitive, result)| {
            let per_vertex: usize = primitive
                .attributes
                .iter()
                .chain(primitive.targets.iter().flatten())
                .map(|a| a.element_size.next_multiple_of(4) + 4)
                .sum();
            per_vertex * result.source.len()
                + (20 + 16 * result.morph_targets.len()) * result.tangents.len()
                + 4 * result.indices.len()
        })
        .sum()
}

/// Writes one processed primitive: its attributes remapped to the split vertices, its TANGENT
/// in `tangent_format` (when it was computed), the new indices and its morph targets (with
/// their TANGENT displacements when computed), into `json`'s slot for it.
/// Streams whose input was meshopt-compressed are written compressed the same way (`codings`).
fn write_primitive(
    json: &mut Value,
    assembly: &mut Assembly,
    (primitive, codings): (&ScenePrimitive, &PrimitiveCodings),
    result: &Tangents,
    tangent_format: Option<TangentFormat>,
) {
    let mut attributes = Map::new();
    for (k, attribute) in primitive.attributes.iter().enumerate() {
        let accessor = assembly.push_attribute(attribute, &result.source, codings.attribute(k));
        attributes.insert(attribute.semantic.clone(), accessor.into());
    }
    if let Some(format) = tangent_format.filter(|_| primitive.compute) {
        let Some(component_type) = format.gltf_component_type() else {
            unreachable!("write checked the format first");
        };
        let stride = format.words() * 4;
        let length = result.tangents.len() * stride;
        let view = match codings.tangent {
            Some(coding) => {
                let mut rows = vec![0; length];
                format.encode_for_gltf_into(&result.tangents, &mut rows);
                assembly.push_compressed_rows(&rows, stride, coding)
            }
            None => assembly.push_view_with(length, Some(ARRAY_BUFFER), None, |out| {
                format.encode_for_gltf_into(&result.tangents, out)
            }),
        };
        let mut accessor = NewAccessor::new(view, component_type, result.tangents.len(), "VEC4");
        accessor.normalized = format != TangentFormat::Float;
        assembly.accessors.push(Entry::New(accessor));
        attributes.insert("TANGENT".into(), (assembly.accessors.len() - 1).into());
    }
    let index_view = match codings.indices {
        Some(coding) => {
            assembly.push_compressed_indices(&result.indices, result.source.len(), coding)
        }
        None => assembly.push_view(
            bytemuck::cast_slice(&result.indices),
            Some(ELEMENT_ARRAY_BUFFER),
            None,
        ),
    };
    assembly.accessors.push(Entry::New(NewAccessor::new(
        index_view,
        5125,
        result.indices.len(),
        "SCALAR",
    )));
    let indices = assembly.accessors.len() - 1;
    // A computed primitive's targets get their own TANGENT displacements (float: the
    // difference of two unit vectors needs [-2, 2]) in place of the file's.
    let computed = tangent_format.is_some() && primitive.compute;
    let targets: Vec<Value> = primitive
        .targets
        .iter()
        .enumerate()
        .map(|(k, target)| {
            let mut map: Map<String, Value> = target
                .iter()
                .enumerate()
                .filter(|(_, a)| !(computed && a.semantic == "TANGENT"))
                .map(|(j, a)| {
                    let coding = codings.target_attribute(k, j);
                    (
                        a.semantic.clone(),
                        assembly.push_attribute(a, &result.source, coding).into(),
                    )
                })
                .collect();
            let first_coding = (0..target.len()).find_map(|j| codings.target_attribute(k, j));
            // All zeros (a target that moves the tangents nowhere): nothing to write.
            let moved = |d: &&Vec<[f32; 3]>| d.iter().any(|v| *v != [0.0; 3]);
            if let Some(displacements) = result
                .morph_targets
                .get(k)
                .and_then(Option::as_ref)
                .filter(moved)
                .filter(|_| computed)
            {
                map.insert(
                    "TANGENT".into(),
                    push_displacements(assembly, displacements, first_coding).into(),
                );
            }
            Value::Object(map)
        })
        .collect();
    let slot = &mut json["meshes"][primitive.mesh_index]["primitives"][primitive.primitive_index];
    slot["attributes"] = Value::Object(attributes);
    slot["indices"] = indices.into();
    slot["mode"] = 4.into();
    if !targets.is_empty() {
        slot["targets"] = Value::Array(targets);
    }
}

/// Integer tangents are KHR_mesh_quantization's; a reader without it must refuse the file
/// rather than misread it: the extension is used and required.
fn require_quantization(json: &mut Value) {
    for list in ["extensionsUsed", "extensionsRequired"] {
        add_extensions(json, list, &["KHR_mesh_quantization"]);
    }
}

/// Adds each of `names` that `json`'s extension `list` lacks.
fn add_extensions(json: &mut Value, list: &str, names: &[&str]) {
    let mut present = json[list].as_array().cloned().unwrap_or_default();
    for name in names {
        if !present.iter().any(|n| n == name) {
            present.push((*name).into());
        }
    }
    json[list] = Value::Array(present);
}

/// Serialises `json` with `assembly`'s views and accessors and writes the output: one `.glb`,
/// or a `.bin` under a fresh name and then the `.gltf` that names it.
fn write_document(
    mut json: Value,
    assembly: Assembly,
    output: &Path,
    binary: bool,
    reads: &[FileId],
    warnings: &mut Vec<String>,
) -> Result<()> {
    let mut blob = assembly.blob;
    let mut buffer = json!({ "byteLength": blob.len() });
    let bin = if binary {
        None
    } else {
        let plan = plan_bin(output, reads)?;
        buffer["uri"] = percent_encode(&plan.name).into();
        warnings.extend(plan.warning.clone());
        Some(plan)
    };
    let buffers = if assembly.fallback > 0 {
        // meshopt's fallback buffer: no data of its own, the compressed views decode into it.
        let fallback: Map<String, Value> = assembly
            .compression
            .iter()
            .map(|name| (name.to_string(), json!({ "fallback": true })))
            .collect();
        for list in ["extensionsUsed", "extensionsRequired"] {
            add_extensions(&mut json, list, &assembly.compression);
        }
        json!([buffer, { "byteLength": assembly.fallback, "extensions": fallback }])
    } else {
        json!([buffer])
    };
    json["buffers"] = buffers;
    let rest = json.as_object_mut().expect("a glTF document is an object");
    rest.shift_remove("accessors");
    rest.shift_remove("bufferViews");
    let document = Document {
        rest,
        accessors: &assembly.accessors,
        views: &assembly.views,
    };
    let mut text =
        serde_json::to_vec(&document).map_err(|e| Error::format(output, e.to_string()))?;
    match bin {
        None => {
            let header = glb_header(&mut text, &mut blob).ok_or_else(|| {
                Error::format(
                    output,
                    "the output would pass the 4 GiB limit of a .glb; write .gltf instead",
                )
            })?;
            let bin_header = &header[20..];
            let pieces: &[&[u8]] = if blob.is_empty() {
                &[&header[..20], &text]
            } else {
                &[&header[..20], &text, bin_header, &blob]
            };
            write_files(&[Target {
                path: output.to_path_buf(),
                placement: Placement::Replace,
                pieces,
            }])?;
        }
        Some(plan) => {
            // The `.bin` under a name nothing else uses, then the `.gltf` that names it: a
            // reader finds the old pair or the new one, whenever the run stops.
            write_files(&[
                Target {
                    path: plan.path.clone(),
                    placement: Placement::New,
                    pieces: &[&blob],
                },
                Target {
                    path: output.to_path_buf(),
                    placement: Placement::Replace,
                    pieces: &[&text],
                },
            ])?;
            for stale in &plan.stale {
                let _ = std::fs::remove_file(stale);
            }
        }
    }
    Ok(())
}

/// A target's TANGENT displacements as an accessor: sparse over zeros (no bufferView) when at
/// least half of the rows are zero, as exporters write morph targets that move part of a mesh;
/// dense otherwise (compressed with a `coding`). Returns the accessor's index.
fn push_displacements(
    assembly: &mut Assembly,
    displacements: &[[f32; 3]],
    coding: Option<Coding>,
) -> usize {
    let moved: Vec<u32> = (0..displacements.len() as u32)
        .filter(|&v| displacements[v as usize] != [0.0; 3])
        .collect();
    if moved.len() * 2 <= displacements.len() {
        let mut attribute = crate::RawAttribute::from_floats("TANGENT", displacements);
        attribute.sparse = Some(crate::Sparse {
            indices: moved,
            base: None,
        });
        let identity: Vec<u32> = (0..displacements.len() as u32).collect();
        return assembly.push_attribute(&attribute, &identity, None);
    }
    let rows: &[u8] = bytemuck::cast_slice(displacements);
    let view = match coding {
        Some(coding) => assembly.push_compressed_rows(rows, 12, coding),
        None => assembly.push_view(rows, Some(ARRAY_BUFFER), None),
    };
    assembly.accessors.push(Entry::New(NewAccessor::new(
        view,
        FLOAT,
        displacements.len(),
        "VEC3",
    )));
    assembly.accessors.len() - 1
}
