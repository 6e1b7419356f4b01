//! Writing a meshopt-compressed input compressed again: which input stream each rewritten
//! stream of a processed primitive replaces, and how it is encoded.
//!
//! The rule: a stream tbn rewrites (an attribute on the split vertices, the new indices, the
//! TANGENT) is compressed when the stream it replaces was, with that stream's extension, mode
//! and codec version. An attribute keeps the input's filter when its bytes are still the
//! input's and its elements fill the stream's rows: the filtered rows are then copied for the
//! split vertices and decode to exactly the attribute's rows. Otherwise (the attribute was
//! repaired, or shares its rows with others) it is written with no filter, which is lossless.
//! TANGENT and the indices follow the POSITION stream when they had none of their own; the
//! indices keep their corner order (see `Assembly::push_compressed_indices`).

use super::assembly::Coding;
use crate::meshopt::Compression;
use crate::{RawAttribute, Scene, ScenePrimitive};
use serde_json::Value;

/// The codings of one processed primitive's streams (`None`: written plain).
#[derive(Default)]
pub(super) struct PrimitiveCodings<'a> {
    attributes: Vec<Option<Coding<'a>>>,
    targets: Vec<Vec<Option<Coding<'a>>>>,
    pub(super) indices: Option<Coding<'a>>,
    pub(super) tangent: Option<Coding<'a>>,
}

impl<'a> PrimitiveCodings<'a> {
    /// The coding of the primitive's attribute `k`.
    pub(super) fn attribute(&self, k: usize) -> Option<Coding<'a>> {
        self.attributes.get(k).copied().flatten()
    }

    /// The coding of attribute `j` of the primitive's morph target `k`.
    pub(super) fn target_attribute(&self, k: usize, j: usize) -> Option<Coding<'a>> {
        self.targets.get(k)?.get(j).copied().flatten()
    }
}

/// The codings of every processed primitive of `scene`, read from `json` (the input's document,
/// before the primitives' slots are cleared). Empty codings when the input was not compressed.
pub(super) fn primitive_codings<'a>(scene: &'a Scene, json: &Value) -> Vec<PrimitiveCodings<'a>> {
    let Some(compression) = &scene.compression else {
        return scene
            .primitives
            .iter()
            .map(|_| PrimitiveCodings::default())
            .collect();
    };
    scene
        .primitives
        .iter()
        .map(|primitive| codings_of(scene, compression, json, primitive))
        .collect()
}

fn codings_of<'a>(
    scene: &'a Scene,
    compression: &'a Compression,
    json: &Value,
    primitive: &ScenePrimitive,
) -> PrimitiveCodings<'a> {
    let slot = &json["meshes"][primitive.mesh_index]["primitives"][primitive.primitive_index];
    let of = |attributes: &Value, attribute: &RawAttribute| {
        coding(
            scene,
            compression,
            json,
            &attributes[&attribute.semantic],
            Some(attribute),
        )
    };
    let attributes: Vec<_> = primitive
        .attributes
        .iter()
        .map(|a| of(&slot["attributes"], a))
        .collect();
    let targets = primitive
        .targets
        .iter()
        .enumerate()
        .map(|(k, target)| target.iter().map(|a| of(&slot["targets"][k], a)).collect())
        .collect();
    let position = primitive
        .attributes
        .iter()
        .position(|a| a.semantic == "POSITION")
        .and_then(|p| attributes[p]);
    let follows = |c: Coding<'a>| c.without_filter();
    let indices = coding(scene, compression, json, &slot["indices"], None)
        .or(position)
        .map(follows);
    PrimitiveCodings {
        attributes,
        targets,
        indices,
        tangent: position.map(follows),
    }
}

/// The coding of the stream behind accessor `reference`, if its view was compressed; with an
/// `attribute`, whether that attribute's elements are still the stream's rows.
fn coding<'a>(
    scene: &'a Scene,
    compression: &'a Compression,
    json: &Value,
    reference: &Value,
    attribute: Option<&RawAttribute>,
) -> Option<Coding<'a>> {
    let accessor = &json["accessors"][reference.as_u64()? as usize];
    if accessor.get("sparse").is_some() {
        return None;
    }
    let view_index = accessor["bufferView"].as_u64()? as usize;
    let stream = compression.views.get(view_index)?.as_ref()?;
    let keeps_filter = attribute.is_some_and(|attribute| {
        let view = &json["bufferViews"][view_index];
        let decoded = view["buffer"]
            .as_u64()
            .and_then(|b| scene.buffers.get(b as usize));
        let size = attribute.element_size;
        stream.filtered.is_some()
            && accessor["byteOffset"].as_u64().unwrap_or(0) == 0
            && size.next_multiple_of(4) == stream.stride
            && attribute.count() <= stream.count
            && attribute.sparse.is_none()
            && decoded.is_some_and(|decoded| {
                decoded
                    .chunks_exact(stream.stride)
                    .zip(attribute.data.chunks_exact(size))
                    .all(|(row, element)| &row[..size] == element)
            })
    });
    Some(Coding::new(stream, keeps_filter))
}
