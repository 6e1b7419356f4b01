//! `tbn preview`: a PNG of the mesh lit with its normal map and its tangents as colours.

use crate::backend::cpu_results;
use crate::backend::{fail_on_validation, validation_from_env};
use anyhow::bail;
use std::path::Path;
use std::process::ExitCode;
use tbn::gpu::ContextOptions;
use tbn::Error;
use tbn_formats::Limits;

/// Encodes RGBA8 pixels as PNG.
fn encode_png(image: &tbn::gpu::preview::Image) -> anyhow::Result<Vec<u8>> {
    let mut bytes = Vec::new();
    let mut encoder = png::Encoder::new(&mut bytes, image.width, image.height);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&image.rgba)?;
    writer.finish()?;
    Ok(bytes)
}

/// How `tbn preview` looks at the mesh.
#[derive(Clone, Copy)]
pub(crate) struct Camera {
    /// Image width and height.
    pub(crate) size: (u32, u32),
    /// Degrees around the vertical axis.
    pub(crate) yaw: f32,
    /// Degrees above the horizon.
    pub(crate) pitch: f32,
}

/// `target`: a morph target and its weight to show applied.
pub(crate) fn preview(
    input: &Path,
    output: &Path,
    camera: &Camera,
    algorithm: tbn::Algorithm,
    device: &Option<String>,
    target: Option<(usize, f32)>,
    limits: &Limits,
) -> anyhow::Result<ExitCode> {
    let Camera {
        size: (width, height),
        yaw,
        pitch,
    } = *camera;
    if !output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
    {
        bail!(Error::Usage(format!(
            "{}: the preview must end in .png",
            output.display()
        )));
    }
    let scene = tbn_formats::load(input, limits)?;
    tbn_formats::check_output(output, &scene.reads)?;
    let (results, _) = cpu_results(&scene, algorithm)?;
    let context = tbn::gpu::Context::new(&ContextOptions {
        device: device.clone(),
        validation: validation_from_env(),
        graphics: true,
    })?;
    let most_side = context.info().max_image_dimension_2d;
    if width > most_side || height > most_side {
        bail!(Error::Usage(format!(
            "--size {width}x{height}: {} draws at most {most_side} pixels a side",
            context.info().name
        )));
    }
    // Each primitive is drawn with its own material's map, and so is each copy of it.
    let slots: Vec<_> = scene
        .primitives
        .iter()
        .enumerate()
        .flat_map(|(p, primitive)| {
            let copies = scene.copies.iter().filter(move |c| c.of == p);
            std::iter::once((primitive, (primitive.mesh_index, primitive.primitive_index)))
                .chain(copies.map(move |c| (primitive, (c.mesh_index, c.primitive_index))))
        })
        .collect();
    let slot_primitive: Vec<usize> = scene
        .primitives
        .iter()
        .enumerate()
        .flat_map(|(p, _)| {
            let copies = scene.copies.iter().filter(move |c| c.of == p).count();
            std::iter::repeat_n(p, 1 + copies)
        })
        .collect();
    let maps = crate::normal_maps::NormalMaps::read(&scene, &slots, most_side);
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let mut morphed_primitives = 0;
    let instances = crate::scene_graph::mesh_instances(&scene.json, |node| {
        crate::scene_graph::gpu_instances(node, |accessor, n| {
            let vectors = match n {
                3 => tbn_formats::accessor_vectors::<3>(&scene, accessor)
                    .map(|v| v.into_iter().map(|e| e.to_vec()).collect()),
                _ => tbn_formats::accessor_vectors::<4>(&scene, accessor)
                    .map(|v| v.into_iter().map(|e| e.to_vec()).collect()),
            };
            vectors.ok()
        })
    });
    let mut drawn = 0usize;
    for (p, (primitive, result)) in scene.primitives.iter().zip(&results).enumerate() {
        let blended = match target {
            Some((k, weight)) if k < primitive.targets.len() => {
                let (positions, normals) = scene.target_displacements(primitive, k)?;
                let zeros = vec![[0.0; 3]; primitive.mesh.vertex_count()];
                let none = vec![[0.0; 3]; result.tangents.len()];
                let tangents = result
                    .morph_targets
                    .get(k)
                    .and_then(Option::as_ref)
                    .unwrap_or(&none);
                morphed_primitives += 1;
                Some(tbn::morph::blended(
                    &primitive.mesh,
                    result,
                    positions.as_deref().unwrap_or(&zeros),
                    normals.as_deref(),
                    tangents,
                    weight,
                ))
            }
            _ => None,
        };
        let (mesh, result) = match &blended {
            Some((mesh, tangents)) => (mesh, tangents),
            None => (&primitive.mesh, result),
        };
        // Every place the scene draws it (the primitive's own mesh and the meshes whose
        // primitives share its accessors), at its node's transform, with that slot's map.
        let own = tbn::gpu::preview::vertices(mesh, result);
        for (k, &(_, (mesh_index, _))) in slots
            .iter()
            .enumerate()
            .filter(|&(k, _)| slot_primitive[k] == p)
        {
            let mut slot_vertices = own.clone();
            crate::normal_maps::apply(&maps, k, &mut slot_vertices, &result.source);
            for world in instances.get(mesh_index).into_iter().flatten() {
                let base = vertices.len() as u32;
                vertices.extend(
                    slot_vertices
                        .iter()
                        .map(|v| crate::scene_graph::placed(v, world)),
                );
                indices.extend(result.indices.iter().map(|&i| base + i));
                drawn += 1;
            }
        }
    }
    if drawn == 0 {
        bail!(Error::Usage(format!(
            "{}: the default scene draws no triangle primitive",
            input.display()
        )));
    }
    if let Some((k, _)) = target.filter(|_| morphed_primitives == 0) {
        bail!(Error::Usage(format!(
            "{}: no primitive has morph target {k}",
            input.display()
        )));
    }
    let normal_map = maps.image.as_ref();
    let image = tbn::gpu::preview::render(
        &context,
        &tbn::gpu::preview::PreviewRequest {
            vertices: &vertices,
            indices: &indices,
            normal_map,
            width,
            height,
            yaw_degrees: yaw,
            pitch_degrees: pitch,
        },
    )?;
    fail_on_validation(context.take_messages())?;
    let (own, procedural) = maps.counts();
    tbn_formats::write_file(output, &encode_png(&image)?, &scene.reads)?;
    println!(
        "{} -> {}: {}x{} preview of {} triangles in {drawn} placed primitive(s) ({} tangents, rendered on {}), normal maps: the file's on {own} primitive(s), procedural on {procedural}",
        input.display(),
        output.display(),
        image.width,
        image.height,
        indices.len() / 3,
        algorithm.name(),
        context.info().name,
    );
    Ok(ExitCode::SUCCESS)
}
