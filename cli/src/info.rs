//! `tbn info` and `tbn devices`: statistics and diagnostics, and the Vulkan devices.

use serde_json::json;
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use tbn_formats::Limits;

pub(crate) fn devices() -> anyhow::Result<ExitCode> {
    let devices = tbn::gpu::list_devices()?;
    let mut stdout = crate::output::stdout();
    if devices.is_empty() {
        writeln!(stdout, "no Vulkan devices")?;
    }
    for d in devices {
        writeln!(
            stdout,
            "{}: {} ({}), driver {}, Vulkan {}\n   maxStorageBufferRange {}, maxComputeWorkGroupCount {:?}, \
             maxMemoryAllocationSize {}, minStorageBufferOffsetAlignment {}, timestampPeriod {} ns",
            d.index,
            d.name,
            d.kind,
            d.driver,
            d.api_version,
            d.max_storage_buffer_range,
            d.max_compute_work_group_count,
            d.max_memory_allocation_size,
            d.min_storage_buffer_offset_alignment,
            d.timestamp_period
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn info(input: &Path, as_json: bool, limits: &Limits) -> anyhow::Result<ExitCode> {
    let scene = tbn_formats::load(input, limits)?;
    let mut rows = Vec::new();
    for primitive in &scene.primitives {
        let tangents = tbn::Algorithm::Mikktspace.compute_cpu(&primitive.mesh, &primitive.label)?;
        let stats = tangents.stats;
        let (zero_area, zero_uv_area) = degenerate_kinds(&primitive.mesh);
        rows.push(json!({
            "primitive": primitive.label,
            "triangles": stats.triangles,
            "vertices": stats.vertices_in,
            "uv_seam_positions": uv_seam_positions(&primitive.mesh),
            "mirrored_faces": stats.mirrored_faces,
            "mirror_seam_vertices": stats.split_vertices,
            "degenerate_faces": stats.degenerate_faces,
            "fallback_vertices": stats.fallback_vertices,
            "zero_area_faces": zero_area,
            "zero_uv_area_faces": zero_uv_area,
            "missing_normals": primitive.normals_generated,
            "texture_coordinates": primitive.uv_source,
            "attributes": primitive
                .attributes
                .iter()
                .map(|a| a.semantic.clone())
                .chain(primitive.has_tangents.then(|| "TANGENT".to_string()))
                .collect::<Vec<_>>(),
            "morph_targets": primitive.targets.len(),
        }));
    }
    let mut stdout = crate::output::stdout();
    if as_json {
        let report = json!({ "input": input.display().to_string(), "primitives": rows, "warnings": scene.warnings });
        writeln!(stdout, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    writeln!(
        stdout,
        "{}: {} triangle primitive(s)",
        input.display(),
        rows.len()
    )?;
    for row in &rows {
        writeln!(
            stdout,
            "  {}\n    {} triangles, {} vertices, attributes {}\n    UV seams at {} positions, {} mirrored faces, \
             {} mirror-seam vertices, {} degenerate faces ({} of zero area, {} of zero UV area), {} fallback tangents, normals {}",
            row["primitive"].as_str().unwrap_or_default(),
            row["triangles"],
            row["vertices"],
            row["attributes"].as_array().map(|a| a.iter().filter_map(|s| s.as_str()).collect::<Vec<_>>().join(" ")).unwrap_or_default(),
            row["uv_seam_positions"],
            row["mirrored_faces"],
            row["mirror_seam_vertices"],
            row["degenerate_faces"],
            row["zero_area_faces"],
            row["zero_uv_area_faces"],
            row["fallback_vertices"],
            if row["missing_normals"].as_bool() == Some(true) { "missing (computed)" } else { "present" },
        )?;
    }
    for warning in &scene.warnings {
        writeln!(stdout, "  warning: {warning}")?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Faces of zero area (in positions) and faces of zero UV area but not of zero area: the two
/// kinds of faces without a tangent of their own.
fn degenerate_kinds(mesh: &tbn::Mesh) -> (usize, usize) {
    let (mut zero_area, mut zero_uv_area) = (0, 0);
    for face in mesh.indices.chunks_exact(3) {
        let p = [0, 1, 2].map(|k| glam::Vec3::from(mesh.positions[face[k] as usize]));
        let t = [0, 1, 2].map(|k| glam::Vec2::from(mesh.uvs[face[k] as usize]));
        if (p[1] - p[0]).cross(p[2] - p[0]) == glam::Vec3::ZERO {
            zero_area += 1;
        } else if (t[1] - t[0]).perp_dot(t[2] - t[0]) == 0.0 {
            zero_uv_area += 1;
        }
    }
    (zero_area, zero_uv_area)
}

/// Positions shared by vertices with different UVs: the UV seams of the mesh.
fn uv_seam_positions(mesh: &tbn::Mesh) -> usize {
    let mut by_position: std::collections::HashMap<[u32; 3], Vec<[u32; 2]>> = Default::default();
    for (p, uv) in mesh.positions.iter().zip(&mesh.uvs) {
        let uvs = by_position.entry(p.map(f32::to_bits)).or_default();
        let uv = uv.map(f32::to_bits);
        if !uvs.contains(&uv) {
            uvs.push(uv);
        }
    }
    by_position.values().filter(|uvs| uvs.len() > 1).count()
}
