//! `tbn preview`: a PNG of the mesh lit with its normal map and its tangents as colours.

use crate::backend::cpu_results;
use crate::backend::{fail_on_validation, validation_from_env};
use anyhow::bail;
use std::path::Path;
use std::process::ExitCode;
use tbn::gpu::ContextOptions;
use tbn::Error;
use tbn_formats::Limits;

pub(crate) fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{text}' is not WIDTHxHEIGHT"))?;
    let parse = |s: &str| match s.trim().parse::<u32>() {
        Ok(v) if (16..=8192).contains(&v) => Ok(v),
        _ => Err(format!("'{s}' is not a size from 16 to 8192")),
    };
    Ok((parse(w)?, parse(h)?))
}

/// The longest side of the normal map the preview samples: larger PNG maps are decoded at an
/// integer fraction of their size (every k-th pixel of every k-th row, row by row, so a huge
/// map never takes its full size in memory), larger JPEG maps are left out with a warning.
const PREVIEW_MAP_SIDE: u64 = 4096;

/// Decodes a PNG or JPEG normal map to RGBA8 for a device whose images reach `most_side`
/// pixels per side (other formats, or a map that cannot be had: `None`, and the procedural
/// pattern, with a warning saying why).
fn decode_normal_map(bytes: &[u8], most_side: u32) -> Option<tbn::gpu::preview::Image> {
    let side = PREVIEW_MAP_SIDE.min(most_side as u64);
    if bytes.starts_with(&[0xFF, 0xD8]) {
        return decode_jpeg(bytes, side as usize);
    }
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().ok()?;
    // The header's size is the file's word: a 200-byte PNG may declare 100000 x 100000 pixels,
    // so nothing is allocated for it beyond one row and the decimated map.
    let (width, height) = (reader.info().width as u64, reader.info().height as u64);
    let step = width.max(height).div_ceil(side).max(1);
    if step > 1 && reader.info().interlaced {
        eprintln!(
            "tbn: warning: the normal map is an interlaced {width}x{height} PNG, over {side} pixels a side; not used"
        );
        return None;
    }
    let (out_width, out_height) = (width.div_ceil(step), height.div_ceil(step));
    let (color, _) = reader.output_color_type();
    let channels = match color {
        png::ColorType::Rgba => 4,
        png::ColorType::Rgb => 3,
        _ => return None,
    };
    let size = (out_width * out_height * 4) as usize;
    if let Err(error) = tbn::memory::ensure_memory(size.saturating_mul(2), "the normal map") {
        eprintln!("tbn: warning: {error}; not used");
        return None;
    }
    let mut rgba = Vec::with_capacity(size);
    let mut y = 0u64;
    while let Ok(Some(row)) = reader.next_row() {
        if y % step == 0 {
            for pixel in row.data().chunks_exact(channels).step_by(step as usize) {
                rgba.extend_from_slice(&pixel[..3]);
                rgba.push(if channels == 4 { pixel[3] } else { 255 });
            }
        }
        y += 1;
    }
    if rgba.len() != size {
        eprintln!(
            "tbn: warning: the {width}x{height} PNG normal map is truncated or corrupt; not used"
        );
        return None;
    }
    if step > 1 {
        eprintln!(
            "tbn: warning: the {width}x{height} normal map is sampled at {out_width}x{out_height} for the preview"
        );
    }
    Some(tbn::gpu::preview::Image {
        width: out_width as u32,
        height: out_height as u32,
        rgba,
    })
}

/// Decodes a JPEG normal map of at most `side` pixels a side to RGBA8 (zune-jpeg), within the
/// memory check; a larger one is left out with a warning.
fn decode_jpeg(bytes: &[u8], side: usize) -> Option<tbn::gpu::preview::Image> {
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGBA)
        .set_max_width(side)
        .set_max_height(side);
    let mut decoder =
        zune_jpeg::JpegDecoder::new_with_options(std::io::Cursor::new(bytes), options);
    if let Err(error) = decoder.decode_headers() {
        eprintln!("tbn: warning: the JPEG normal map cannot be read ({error}); not used");
        return None;
    }
    let info = decoder.info()?;
    let size = decoder.output_buffer_size()?;
    if let Err(error) = tbn::memory::ensure_memory(size.saturating_mul(2), "the normal map") {
        eprintln!("tbn: warning: {error}; not used");
        return None;
    }
    let rgba = decoder
        .decode()
        .map_err(|error| {
            eprintln!("tbn: warning: the JPEG normal map cannot be decoded ({error}); not used")
        })
        .ok()?;
    Some(tbn::gpu::preview::Image {
        width: info.width as u32,
        height: info.height as u32,
        rgba,
    })
}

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
    let mut vertices = Vec::new();
    let mut indices = Vec::new();
    let mut morphed_primitives = 0;
    let instances = crate::scene_graph::mesh_instances(&scene.json);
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
        // primitives share its accessors), at its node's transform.
        let own = tbn::gpu::preview::vertices(mesh, result);
        let meshes = std::iter::once(primitive.mesh_index).chain(
            scene
                .copies
                .iter()
                .filter(|c| c.of == p)
                .map(|c| c.mesh_index),
        );
        for world in meshes.flat_map(|m| instances.get(m).cloned().unwrap_or_default()) {
            let base = vertices.len() as u32;
            vertices.extend(own.iter().map(|v| crate::scene_graph::placed(v, &world)));
            indices.extend(result.indices.iter().map(|&i| base + i));
            drawn += 1;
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
    let normal_map = match scene.primitives.as_slice() {
        [only] => tbn_formats::normal_texture_bytes(&scene, only)
            .and_then(|b| decode_normal_map(&b, most_side)),
        _ => None,
    };
    let image = tbn::gpu::preview::render(
        &context,
        &tbn::gpu::preview::PreviewRequest {
            vertices: &vertices,
            indices: &indices,
            normal_map: normal_map.as_ref(),
            width,
            height,
            yaw_degrees: yaw,
            pitch_degrees: pitch,
        },
    )?;
    fail_on_validation(context.take_messages())?;
    tbn_formats::write_file(output, &encode_png(&image)?, &scene.reads)?;
    println!(
        "{} -> {}: {}x{} preview of {} triangles in {drawn} placed primitive(s) ({} tangents, rendered on {}), normal map: {}",
        input.display(),
        output.display(),
        image.width,
        image.height,
        indices.len() / 3,
        algorithm.name(),
        context.info().name,
        if normal_map.is_some() {
            "the file's"
        } else {
            "procedural"
        }
    );
    Ok(ExitCode::SUCCESS)
}
