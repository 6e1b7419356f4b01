//! Embedding tbn in an engine: the engine (plain ash, in `engine/`) owns the instance, device,
//! queue, device-local vertex buffers, command buffer and fence; tbn records its passes into
//! that command buffer, reading and writing the engine's buffers. The result is read back and
//! checked against the CPU reference.
//!
//!     cargo run --example embed

#[path = "engine/mod.rs"]
mod engine;

use engine::{Engine, Layout};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let engine = Engine::new(None)?;
    let mesh = tbn::generate::mirrored_torus(96, 48);
    let uploaded = engine::upload(&engine, &mesh, Layout::Interleaved);
    let outputs = engine::outputs(&engine, &uploaded.input);
    {
        let core = tbn::gpu::TangentPipelines::new(
            &engine.instance,
            engine.physical_device,
            &engine.device,
        )?;
        let mut recording = None;
        let mut result = Ok(());
        engine.submit(|command_buffer| {
            engine::before_tbn(&engine, command_buffer);
            // SAFETY: the buffers are the engine's, alive and large enough; `recording` lives
            // until `submit` has waited on its fence.
            match unsafe {
                core.record(
                    command_buffer,
                    tbn::Algorithm::Mikktspace,
                    &uploaded.input,
                    &outputs.output,
                )
            } {
                Ok(r) => recording = Some(r),
                Err(e) => result = Err(e),
            }
            engine::after_tbn(&engine, command_buffer);
        });
        result?;
        drop(recording);
    }
    let (tangents, indices, source) = engine::read_back(&engine, &outputs);
    let reference = tbn::mikktspace::compute(&mesh, "torus")?;
    let identical = tangents
        .iter()
        .zip(&reference.tangents)
        .filter(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits))
        .count();
    let same = tangents.len() == reference.tangents.len()
        && indices == reference.indices
        && source == reference.source;
    println!(
        "embed: {} triangles, {} -> {} vertices ({} split), {identical}/{} tangents bit-identical to the CPU reference: {}",
        mesh.triangle_count(),
        mesh.vertex_count(),
        tangents.len(),
        tangents.len() - mesh.vertex_count(),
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
        return Err(format!("{} validation messages", messages.len()).into());
    }
    Ok(())
}
