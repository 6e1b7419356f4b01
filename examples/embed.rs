//! Embedding tbn in an engine: the engine (plain ash, in `engine/`) owns the instance, device,
//! queue, device-local vertex buffers, command buffer and fence; tbn records its passes into
//! that command buffer, reading and writing the engine's buffers, with a scratch object the
//! engine keeps for all its meshes. The engine then builds its final vertex array (each split
//! vertex copies the attributes of its source) and the result is checked against the CPU
//! reference, with the validation layers on: any message fails the example.
//!
//!     cargo run --example embed

#[path = "engine/mod.rs"]
mod engine;

use engine::{Engine, Layout};
use tbn::gpu::{PipelineOptions, ScratchCapacity, TangentPipelines};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let engine = Engine::new(Some(false))?;
    let mesh = tbn::generate::mirrored_torus(96, 48);
    let uploaded = engine::upload(&engine, &mesh, Layout::Interleaved);
    let outputs = engine::outputs(&engine, &uploaded.input);
    {
        // SAFETY: the engine's handles are related and its device outlives `core` and
        // `scratch` (both dropped at the end of this block, before `engine.close()`).
        let core = unsafe {
            TangentPipelines::new(
                &engine.instance,
                engine.physical_device,
                &engine.device,
                &PipelineOptions::default(),
            )
        }?;
        // Once, for the largest mesh the engine will load.
        let mut scratch = core.create_scratch(ScratchCapacity {
            algorithm: tbn::Algorithm::Mikktspace,
            vertices: 1 << 16,
            triangles: 1 << 17,
        })?;
        let mut result = Ok(());
        engine.submit(|command_buffer| {
            engine::before_tbn(&engine, command_buffer);
            // SAFETY: the buffers are the engine's, alive, STORAGE_BUFFER and sized by
            // output_sizes; `submit` waits on its fence before the scratch is retired.
            result = unsafe {
                core.record(
                    command_buffer,
                    &mut scratch,
                    tbn::Algorithm::Mikktspace,
                    &uploaded.input,
                    &outputs.output,
                )
            }
            .map(|_| ());
            engine::after_tbn(&engine, command_buffer);
        });
        result?;
        // SAFETY: `submit` waited on the command buffer's fence.
        unsafe { scratch.retire() };
    }
    if let Some(problem) = engine::read_header(&engine, &outputs).problem {
        return Err(format!("the GPU refused the mesh: {problem}").into());
    }
    let (tangents, indices, source) = engine::read_back(&engine, &outputs);
    // The engine's final vertices: every output vertex copies its source's attributes (here
    // position and uv) and takes its tangent.
    let vertices: Vec<([f32; 3], [f32; 2], [f32; 4])> = source
        .iter()
        .zip(&tangents)
        .map(|(&s, &t)| (mesh.positions[s as usize], mesh.uvs[s as usize], t))
        .collect();
    let reference = tbn::Algorithm::Mikktspace.compute_cpu(&mesh, "torus")?;
    let identical = tangents
        .iter()
        .zip(&reference.tangents)
        .filter(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits))
        .count();
    let same = tangents.len() == reference.tangents.len()
        && indices == reference.indices
        && source == reference.source
        && indices.iter().all(|&i| (i as usize) < vertices.len());
    println!(
        "embed: {} triangles, {} -> {} vertices ({} split), {identical}/{} tangents bit-identical to the CPU reference: {}",
        mesh.triangle_count(),
        mesh.vertex_count(),
        vertices.len(),
        vertices.len() - mesh.vertex_count(),
        reference.tangents.len(),
        if same && identical == reference.tangents.len() { "ok" } else { "MISMATCH" }
    );
    for buffer in uploaded.buffers {
        engine.destroy(buffer);
    }
    engine.destroy(outputs.buffer);
    let messages = engine.close();
    if !same {
        return Err("the GPU result differs from the CPU reference".into());
    }
    if !messages.is_empty() {
        return Err(format!(
            "{} validation messages:\n{}",
            messages.len(),
            messages.join("\n")
        )
        .into());
    }
    Ok(())
}
