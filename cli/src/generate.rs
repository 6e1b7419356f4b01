//! `tbn generate`: a generated test mesh written to a file.

use crate::args::MeshKind;
use anyhow::bail;
use std::path::Path;
use std::process::ExitCode;
use tbn::Error;

/// The most triangles `tbn generate` makes (about 10 GB of mesh and file).
const MOST_GENERATED_TRIANGLES: u64 = 100_000_000;

pub(crate) fn generate(kind: MeshKind, output: &Path, triangles: u64) -> anyhow::Result<ExitCode> {
    use tbn::generate as g;
    if triangles > MOST_GENERATED_TRIANGLES {
        bail!(Error::Usage(format!(
            "generate --triangles {triangles}: at most {MOST_GENERATED_TRIANGLES}"
        )));
    }
    if !output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("glb") || e.eq_ignore_ascii_case("gltf"))
    {
        bail!(Error::Usage(format!(
            "{}: the output must end in .glb or .gltf",
            output.display()
        )));
    }
    tbn_formats::check_output(output, &[])?;
    // The mesh (about 40 bytes a triangle with its normals) and the file being assembled.
    tbn::ensure_memory(
        (triangles as usize).saturating_mul(100),
        &format!("generate: {triangles} triangles"),
    )?;
    let side = |per_cell: f64| ((triangles as f64 / per_cell).sqrt().round() as u32).max(1);
    let (name, mesh) = match kind {
        MeshKind::Torus => ("torus", g::torus_with_triangles(triangles)),
        MeshKind::Sphere => ("sphere", g::uv_sphere(side(1.0), side(4.0))),
        MeshKind::NoisyGrid => ("noisy-grid", g::grid(side(2.0), 4.0, false)),
        MeshKind::MirroredGrid => ("mirrored-grid", g::grid(side(2.0), 1.0, true)),
    };
    let count = mesh.triangle_count();
    let scene = tbn_formats::scene_from_mesh(name, mesh.with_smooth_normals());
    tbn_formats::write_gltf_without_tangents(&scene, output)?;
    println!("{}: {name}, {count} triangles", output.display());
    Ok(ExitCode::SUCCESS)
}
