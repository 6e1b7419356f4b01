//! tbn inside an engine: the test's own instance and device (plain ash, examples/engine), its
//! own device-local buffers in interleaved and separate layouts, several meshes recorded into
//! one command buffer by two tbn instances on one device (one made from raw handles). Results
//! must equal the standalone path bit for bit, and the validation layers (core or
//! synchronization, from TBN_VALIDATION) must report nothing, teardown included.

mod common;
#[path = "../examples/engine/mod.rs"]
mod engine;

use engine::{Engine, Layout};
use tbn::gpu::TangentPipelines;
use tbn::Algorithm;

fn engine() -> Option<Engine> {
    let sync = common::validation() == tbn::gpu::Validation::Synchronization;
    match Engine::new(Some(sync)) {
        Ok(engine) => Some(engine),
        Err(e) if std::env::var("TBN_REQUIRE_GPU").is_ok_and(|v| v == "1") => {
            panic!("TBN_REQUIRE_GPU=1 but: {e}")
        }
        Err(e) => {
            eprintln!("SKIPPED: no Vulkan device for the embedding test ({e})");
            None
        }
    }
}

#[test]
fn engine_buffers_several_meshes_two_instances_one_command_buffer() {
    let Some(standalone) = common::gpu() else {
        return;
    };
    let Some(engine) = engine() else { return };
    let meshes = [
        (tbn::generate::mirrored_torus(64, 32), Layout::Interleaved),
        (tbn::generate::uv_sphere(40, 20), Layout::Separate),
        (tbn::generate::grid(30, 6.0, true), Layout::Interleaved),
        (tbn::generate::mirrored_torus(20, 10), Layout::Separate),
    ];
    {
        let first = TangentPipelines::new(&engine.instance, engine.physical_device, &engine.device)
            .unwrap();
        // SAFETY: the handles are the engine's, related, and outlive `second`.
        let second = unsafe {
            TangentPipelines::from_raw(
                engine.entry.static_fn().get_instance_proc_addr,
                engine.instance.handle(),
                engine.physical_device,
                engine.device.handle(),
            )
        }
        .unwrap();
        let uploads: Vec<_> = meshes
            .iter()
            .map(|(mesh, layout)| engine::upload(&engine, mesh, *layout))
            .collect();
        let outputs: Vec<_> = uploads
            .iter()
            .map(|u| engine::outputs(&engine, &u.input))
            .collect();
        let mut recordings = Vec::new();
        engine.submit(|command_buffer| {
            engine::before_tbn(&engine, command_buffer);
            for (i, (upload, output)) in uploads.iter().zip(&outputs).enumerate() {
                let core = if i % 2 == 0 { &first } else { &second };
                // SAFETY: the engine's buffers are alive and sized by output_sizes; the
                // recordings are kept until submit() has waited on the fence.
                recordings.push(
                    unsafe {
                        core.record(
                            command_buffer,
                            Algorithm::Mikktspace,
                            &upload.input,
                            &output.output,
                        )
                    }
                    .unwrap(),
                );
            }
            engine::after_tbn(&engine, command_buffer);
        });
        drop(recordings);
        for ((mesh, layout), output) in meshes.iter().zip(&outputs) {
            let (tangents, indices, source) = engine::read_back(&engine, output);
            let (expected, _) = standalone
                .compute(mesh, Algorithm::Mikktspace, "mesh", &Default::default())
                .unwrap();
            let bits = |t: &[[f32; 4]]| t.iter().map(|v| v.map(f32::to_bits)).collect::<Vec<_>>();
            assert_eq!(
                bits(&tangents),
                bits(&expected.tangents),
                "{layout:?}: tangents"
            );
            assert_eq!(indices, expected.indices, "{layout:?}: indices");
            assert_eq!(source, expected.source, "{layout:?}: split sources");
        }
        for upload in uploads {
            for buffer in upload.buffers {
                engine.destroy(buffer);
            }
        }
        for output in outputs {
            engine.destroy(output.buffer);
        }
    }
    common::assert_no_validation_messages(&standalone);
    let messages = engine.close();
    assert!(
        messages.is_empty(),
        "{} validation messages:\n{}",
        messages.len(),
        messages.join("\n")
    );
}

#[test]
fn too_small_outputs_and_bad_strides_are_errors_not_undefined_behaviour() {
    let Some(engine) = engine() else { return };
    {
        let core = TangentPipelines::new(&engine.instance, engine.physical_device, &engine.device)
            .unwrap();
        let mesh = tbn::generate::mirrored_torus(8, 6);
        let upload = engine::upload(&engine, &mesh, Layout::Separate);
        let outputs = engine::outputs(&engine, &upload.input);
        let mut short = outputs.output;
        short.tangents.size -= 16;
        let mut odd = upload.input;
        odd.positions.stride = 14;
        let mut errors = Vec::new();
        engine.submit(|command_buffer| {
            for (input, output) in [(&upload.input, &short), (&odd, &outputs.output)] {
                // SAFETY: valid engine buffers; both calls must fail before recording anything.
                match unsafe { core.record(command_buffer, Algorithm::Mikktspace, input, output) } {
                    Ok(_) => errors.push("accepted".to_string()),
                    Err(e) => errors.push(e.to_string()),
                }
            }
        });
        assert!(errors[0].contains("tangents range"), "{errors:?}");
        assert!(errors[1].contains("multiples of 4"), "{errors:?}");
        for buffer in upload.buffers {
            engine.destroy(buffer);
        }
        engine.destroy(outputs.buffer);
    }
    let messages = engine.close();
    assert!(messages.is_empty(), "{messages:?}");
}
