//! tbn inside an engine: the test's own instance and device (plain ash, examples/engine), its
//! own device-local buffers in interleaved and separate layouts, meshes recorded into the
//! engine's command buffers with scratch objects the engine keeps. Results must equal the
//! standalone path bit for bit, every misuse an engine can make must give an error or a status
//! word (never a crash or an out-of-bounds access), and the validation layers (core or
//! synchronization, from TBN_VALIDATION) must report nothing, teardown included.

mod common;
#[path = "../examples/engine/mod.rs"]
mod engine;

use ash::vk;
use engine::{Engine, Layout};
use tbn::gpu::{
    IndexType, PipelineOptions, Scratch, ScratchCapacity, TangentPipelines, VertexStream,
};
use tbn::Algorithm;
use tbn::MeshProblem;

fn engine_with(api_version: u32) -> Option<Engine> {
    let sync = common::validation() == tbn::gpu::Validation::Synchronization;
    match Engine::with_api_version(Some(sync), api_version) {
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

fn engine() -> Option<Engine> {
    engine_with(vk::API_VERSION_1_2)
}

/// The pipelines of both algorithms on the engine's device.
fn pipelines(engine: &Engine) -> TangentPipelines {
    // SAFETY: the engine's handles are related; every test drops the pipelines and scratch
    // objects before `engine.close()` destroys the device.
    unsafe {
        TangentPipelines::new(
            &engine.instance,
            engine.physical_device,
            &engine.device,
            &PipelineOptions::default(),
        )
    }
    .unwrap()
}

fn scratch_for(core: &TangentPipelines, mesh: &tbn::Mesh) -> Scratch {
    core.create_scratch(ScratchCapacity {
        algorithm: Algorithm::Mikktspace,
        vertices: mesh.vertex_count() as u32,
        triangles: mesh.triangle_count() as u32,
    })
    .unwrap()
}

/// Records one mesh into a fresh command buffer of the engine (the contract's barriers around
/// it), submits it, waits, and retires the scratch.
fn record_and_wait(
    engine: &Engine,
    core: &TangentPipelines,
    scratch: &mut Scratch,
    algorithm: Algorithm,
    input: &tbn::gpu::MeshInput,
    output: &tbn::gpu::MeshOutput,
) {
    engine.submit(|command_buffer| {
        engine::before_tbn(engine, command_buffer);
        // SAFETY: the engine's valid buffers of the sizes output_sizes gives (bad values in
        // them are allowed); the scratch is retired only after submit() has waited.
        unsafe { core.record(command_buffer, scratch, algorithm, input, output) }.unwrap();
        engine::after_tbn(engine, command_buffer);
    });
    // SAFETY: submit() waited on the command buffer's fence.
    unsafe { scratch.retire() };
}

fn bits(t: &[[f32; 4]]) -> Vec<[u32; 4]> {
    t.iter().map(|v| v.map(f32::to_bits)).collect()
}

/// Closes the engine and fails on any validation message except the ones `allowed` matches.
fn close_clean(engine: Engine, allowed: &[&str]) {
    let messages: Vec<String> = engine
        .close()
        .into_iter()
        .filter(|m| !allowed.iter().any(|a| m.contains(a)))
        .collect();
    assert!(
        messages.is_empty(),
        "{} validation messages:\n{}",
        messages.len(),
        messages.join("\n")
    );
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
        let first = pipelines(&engine);
        // SAFETY: the handles are the engine's, related, and outlive `second`.
        let second = unsafe {
            TangentPipelines::from_raw(
                engine.entry.static_fn().get_instance_proc_addr,
                engine.instance.handle(),
                engine.physical_device,
                engine.device.handle(),
                &PipelineOptions {
                    algorithms: &[Algorithm::Mikktspace],
                    ..Default::default()
                },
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
        // One scratch per mesh in flight: all four are in one command buffer.
        let cores: Vec<&TangentPipelines> = (0..meshes.len())
            .map(|i| if i % 2 == 0 { &first } else { &second })
            .collect();
        let mut scratches: Vec<Scratch> = meshes
            .iter()
            .zip(&cores)
            .map(|((mesh, _), core)| scratch_for(core, mesh))
            .collect();
        engine.submit(|command_buffer| {
            engine::before_tbn(&engine, command_buffer);
            for (i, (upload, output)) in uploads.iter().zip(&outputs).enumerate() {
                // SAFETY: the engine's buffers are alive and sized by output_sizes; submit()
                // waits on the fence before the scratch objects are retired.
                unsafe {
                    cores[i].record(
                        command_buffer,
                        &mut scratches[i],
                        Algorithm::Mikktspace,
                        &upload.input,
                        &output.output,
                    )
                }
                .unwrap();
            }
            engine::after_tbn(&engine, command_buffer);
        });
        for scratch in &mut scratches {
            // SAFETY: submit() waited on the fence.
            unsafe { scratch.retire() };
        }
        for ((mesh, layout), output) in meshes.iter().zip(&outputs) {
            assert_eq!(engine::read_header(&engine, output).problem, None);
            let (tangents, indices, source) = engine::read_back(&engine, output);
            let (expected, _) = standalone
                .compute(mesh, Algorithm::Mikktspace, "mesh")
                .unwrap();
            assert_eq!(
                bits(&tangents),
                bits(&expected.tangents),
                "{layout:?}: tangents"
            );
            assert_eq!(indices, expected.indices, "{layout:?}: indices");
            assert_eq!(source, expected.source, "{layout:?}: split sources");
        }
        drop(scratches);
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
    close_clean(engine, &[]);
}

#[test]
fn bad_ranges_strides_and_scratch_misuse_are_errors_recording_nothing() {
    let Some(engine) = engine() else { return };
    {
        let core = pipelines(&engine);
        let other = pipelines(&engine);
        let mesh = tbn::generate::mirrored_torus(8, 6);
        let upload = engine::upload(&engine, &mesh, Layout::Separate);
        let outputs = engine::outputs(&engine, &upload.input);
        let mut scratch = scratch_for(&core, &mesh);
        let mut foreign = scratch_for(&other, &mesh);
        let mut small = core
            .create_scratch(ScratchCapacity {
                algorithm: Algorithm::Lengyel,
                vertices: 10,
                triangles: 10,
            })
            .unwrap();
        let mut short = outputs.output;
        short.tangents.size -= 16;
        let mut odd = upload.input;
        odd.positions.stride = 14;
        let mut past_end = upload.input;
        past_end.positions = VertexStream {
            offset: 1 << 20,
            ..past_end.positions
        };
        past_end.positions.range.size += 1 << 20;
        let mut null = upload.input;
        null.uvs.range.buffer = vk::Buffer::null();
        let mut errors = Vec::new();
        engine.record_only(|command_buffer| {
            // Which scratch: 0 the right one, 1 another pipelines', 2 too small.
            let cases: [(&tbn::gpu::MeshInput, &tbn::gpu::MeshOutput, usize); 6] = [
                (&upload.input, &short, 0),
                (&odd, &outputs.output, 0),
                (&past_end, &outputs.output, 0),
                (&null, &outputs.output, 0),
                (&upload.input, &outputs.output, 1),
                (&upload.input, &outputs.output, 2),
            ];
            for (input, output, which) in cases {
                let scratch = match which {
                    0 => &mut scratch,
                    1 => &mut foreign,
                    _ => &mut small,
                };
                // SAFETY: valid engine buffers; every call must fail before recording.
                match unsafe {
                    core.record(
                        command_buffer,
                        scratch,
                        Algorithm::Mikktspace,
                        input,
                        output,
                    )
                } {
                    Ok(_) => errors.push("accepted".to_string()),
                    Err(e) => errors.push(e.to_string()),
                }
            }
            // A recorded scratch is pending: a second recording is refused.
            // SAFETY: valid buffers; the command buffer is freed unsubmitted, then retired.
            unsafe {
                core.record(
                    command_buffer,
                    &mut scratch,
                    Algorithm::Mikktspace,
                    &upload.input,
                    &outputs.output,
                )
            }
            .unwrap();
            // SAFETY: as above.
            let again = unsafe {
                core.record(
                    command_buffer,
                    &mut scratch,
                    Algorithm::Mikktspace,
                    &upload.input,
                    &outputs.output,
                )
            };
            errors.push(again.map_or_else(|e| e.to_string(), |_| "accepted".into()));
        });
        // SAFETY: the command buffer was freed without being submitted.
        unsafe { scratch.retire() };
        let expected = [
            "tangents range holds",
            "multiples of 4",
            "ends past its buffer",
            "buffer is null",
            "other pipelines",
            "this mesh needs",
            "still pending",
        ];
        for (error, expected) in errors.iter().zip(expected) {
            assert!(error.contains(expected), "{expected}: {errors:?}");
        }
        assert_eq!(errors.len(), expected.len());
        drop((scratch, foreign, small));
        for buffer in upload.buffers {
            engine.destroy(buffer);
        }
        engine.destroy(outputs.buffer);
    }
    close_clean(engine, &[]);
}

/// Records `mesh` (uploaded as is, however bad) on the engine and returns the decoded header,
/// the output indices and the output vertex count.
fn run_unchecked(
    engine: &Engine,
    core: &TangentPipelines,
    mesh: &tbn::Mesh,
    algorithm: Algorithm,
) -> (tbn::gpu::InfoHeader, Vec<u32>, usize) {
    let upload = engine::upload(engine, mesh, Layout::Interleaved);
    let outputs = engine::outputs(engine, &upload.input);
    let mut scratch = scratch_for(core, mesh);
    record_and_wait(
        engine,
        core,
        &mut scratch,
        algorithm,
        &upload.input,
        &outputs.output,
    );
    let header = engine::read_header(engine, &outputs);
    let (tangents, indices, _) = engine::read_back(engine, &outputs);
    for buffer in upload.buffers {
        engine.destroy(buffer);
    }
    engine.destroy(outputs.buffer);
    (header, indices, tangents.len())
}

#[test]
fn bad_indices_and_non_finite_values_give_the_cpus_problem_and_stay_in_bounds() {
    let Some(engine) = engine() else { return };
    {
        let core = pipelines(&engine);
        let good = tbn::generate::mirrored_torus(12, 8);
        let v = good.vertex_count() as u32;
        let mut cases: Vec<(&str, tbn::Mesh)> = Vec::new();
        for (name, position, value) in [
            ("off by one", 7, v),
            ("0x3fffffff", 30, 0x3fff_ffff),
            ("u32::MAX", 0, u32::MAX),
        ] {
            let mut mesh = good.clone();
            mesh.indices[position] = value;
            mesh.indices[position + 40] = value;
            cases.push((name, mesh));
        }
        for (name, value) in [("NaN", f32::NAN), ("infinity", f32::INFINITY)] {
            for attribute in 0..3 {
                let mut mesh = good.clone();
                match attribute {
                    0 => mesh.positions[5][1] = value,
                    1 => mesh.uvs[9][0] = value,
                    _ => {
                        let mut normals = tbn::normals::input_normals(&mesh).into_owned();
                        normals[3][2] = value;
                        normals[20][0] = value;
                        mesh.normals = Some(normals);
                    }
                }
                mesh.positions[40][0] = if attribute == 0 { value } else { 0.5 };
                cases.push((name, mesh));
            }
        }
        let mut both = good.clone();
        both.indices[10] = v + 3;
        both.positions[0][0] = f32::NAN;
        cases.push(("index and NaN", both));
        for (name, mesh) in &cases {
            let expected = mesh.validate().expect_err(name);
            for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
                let (header, indices, vertices) = run_unchecked(&engine, &core, mesh, algorithm);
                let problem = header.problem.clone().unwrap_or_else(|| {
                    panic!("{name} {algorithm:?}: no problem reported: {header:?}")
                });
                match (&problem, &expected) {
                    (
                        MeshProblem::NonFinite {
                            attribute: a,
                            vertex: x,
                            value: p,
                        },
                        MeshProblem::NonFinite {
                            attribute: b,
                            vertex: y,
                            value: q,
                        },
                    ) => assert!(
                        a == b && x == y && p.to_bits() == q.to_bits(),
                        "{name}: {problem} / {expected}"
                    ),
                    _ => assert_eq!(problem, expected, "{name} {algorithm:?}"),
                }
                let count = v as usize + header.split_vertices as usize;
                assert!(count <= vertices, "{name}: {count} > {vertices}");
                assert!(
                    indices.iter().all(|&i| (i as usize) < count),
                    "{name} {algorithm:?}: an output index is past the {count} output vertices"
                );
            }
        }
        let (header, _, _) = run_unchecked(&engine, &core, &good, Algorithm::Mikktspace);
        assert_eq!(header.problem, None);
    }
    close_clean(engine, &[]);
}

#[test]
fn an_api_version_1_0_instance_gets_the_same_results_and_no_validation_message() {
    let Some(standalone) = common::gpu() else {
        return;
    };
    let Some(engine) = engine_with(vk::API_VERSION_1_0) else {
        return;
    };
    {
        let core = pipelines(&engine);
        let mesh = tbn::generate::mirrored_torus(24, 12);
        for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
            let upload = engine::upload(&engine, &mesh, Layout::Separate);
            let outputs = engine::outputs(&engine, &upload.input);
            let mut scratch = scratch_for(&core, &mesh);
            record_and_wait(
                &engine,
                &core,
                &mut scratch,
                algorithm,
                &upload.input,
                &outputs.output,
            );
            let (tangents, indices, _) = engine::read_back(&engine, &outputs);
            let (expected, _) = standalone.compute(&mesh, algorithm, "torus").unwrap();
            assert_eq!(bits(&tangents), bits(&expected.tangents), "{algorithm:?}");
            assert_eq!(indices, expected.indices);
            for buffer in upload.buffers {
                engine.destroy(buffer);
            }
            engine.destroy(outputs.buffer);
        }
    }
    close_clean(engine, &[]);
}

#[test]
fn sixteen_bit_indices_and_v_down_uvs_give_the_same_bits_as_their_u32_v_up_twins() {
    let Some(engine) = engine() else { return };
    {
        let core = pipelines(&engine);
        let mut mesh = tbn::generate::mirrored_torus(30, 14);
        let mut v_down = mesh.clone();
        v_down.uvs = tbn_formats::flip_v(&mesh.uvs);
        // What the GPU reads back from v-down data: 1 - (1 - v), not always v.
        mesh.uvs = tbn_formats::flip_v(&v_down.uvs);
        for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
            let run = |mesh: &tbn::Mesh, u16_indices: bool, uvs_v_down: bool| {
                let mut upload = engine::upload(&engine, mesh, Layout::Interleaved);
                if u16_indices {
                    let short: Vec<u16> = mesh.indices.iter().map(|&i| i as u16).collect();
                    let mut bytes: Vec<u8> = bytemuck::cast_slice(&short).to_vec();
                    bytes.resize(bytes.len().next_multiple_of(4), 0);
                    let buffer = engine.device_buffer(&bytes, tbn::gpu::REQUIREMENTS.buffer_usage);
                    upload.input.indices = tbn::gpu::BufferRange {
                        buffer: buffer.buffer,
                        offset: 0,
                        size: bytes.len() as u64,
                    };
                    upload.input.index_type = IndexType::U16;
                    upload.buffers.push(buffer);
                }
                upload.input.uvs_v_down = uvs_v_down;
                let outputs = engine::outputs(&engine, &upload.input);
                let mut scratch = scratch_for(&core, mesh);
                record_and_wait(
                    &engine,
                    &core,
                    &mut scratch,
                    algorithm,
                    &upload.input,
                    &outputs.output,
                );
                let result = engine::read_back(&engine, &outputs);
                for buffer in upload.buffers {
                    engine.destroy(buffer);
                }
                engine.destroy(outputs.buffer);
                result
            };
            let plain = run(&mesh, false, false);
            let (tangents, indices, source) = run(&v_down, true, true);
            assert_eq!(bits(&tangents), bits(&plain.0), "{algorithm:?}");
            assert_eq!((indices, source), (plain.1, plain.2), "{algorithm:?}");
        }
    }
    close_clean(engine, &[]);
}

/// Leaked on purpose: the objects a pending scratch keeps, which the validation layers list
/// when the engine destroys its device.
const LEAKED: &[&str] = &[
    "VUID-vkDestroyDevice-device-00378",
    "VUID-vkDestroyDevice-device-05137",
];

#[test]
fn dropping_a_pending_scratch_or_the_pipelines_early_leaks_instead_of_crashing() {
    let Some(engine) = engine() else { return };
    {
        let mesh = tbn::generate::mirrored_torus(16, 8);
        let upload = engine::upload(&engine, &mesh, Layout::Separate);
        let outputs = engine::outputs(&engine, &upload.input);
        let core = pipelines(&engine);
        let mut held = scratch_for(&core, &mesh);
        let before = core.live_objects();
        engine.submit(|command_buffer| {
            engine::before_tbn(&engine, command_buffer);
            // SAFETY: valid buffers; the scratch is dropped pending below, which is what this
            // test is about (it is never retired).
            unsafe {
                core.record(
                    command_buffer,
                    &mut held,
                    Algorithm::Lengyel,
                    &upload.input,
                    &outputs.output,
                )
            }
            .unwrap();
            engine::after_tbn(&engine, command_buffer);
            // Before submit: both the scratch and the pipelines go while the command buffer
            // still refers to them.
            assert!(held.is_pending());
            drop(held);
            drop(core);
        });
        assert_eq!(before, 2, "one allocation and one pool per scratch");
        let (tangents, indices, _) = engine::read_back(&engine, &outputs);
        let expected = tbn::Algorithm::Lengyel.compute_cpu(&mesh, "torus").unwrap();
        assert_eq!(bits(&tangents), bits(&expected.tangents));
        assert_eq!(indices, expected.indices);
        for buffer in upload.buffers {
            engine.destroy(buffer);
        }
        engine.destroy(outputs.buffer);
    }
    close_clean(engine, LEAKED);
}

#[test]
fn a_mesh_recorded_on_a_worker_thread_is_retired_on_another() {
    fn send_and_sync<T: Send + Sync>() {}
    send_and_sync::<TangentPipelines>();
    send_and_sync::<Scratch>();
    let Some(engine) = engine() else { return };
    {
        let core = pipelines(&engine);
        let mesh = tbn::generate::uv_sphere(24, 12);
        let upload = engine::upload(&engine, &mesh, Layout::Interleaved);
        let outputs = engine::outputs(&engine, &upload.input);
        let mut slot = Some(scratch_for(&core, &mesh));
        engine.submit(|command_buffer| {
            engine::before_tbn(&engine, command_buffer);
            let taken = slot.take().unwrap();
            let back = std::thread::scope(|s| {
                s.spawn(|| {
                    let mut scratch = taken;
                    // SAFETY: valid buffers; the main thread retires the scratch after the
                    // fence; the command buffer's pool is not used meanwhile.
                    unsafe {
                        core.record(
                            command_buffer,
                            &mut scratch,
                            Algorithm::Mikktspace,
                            &upload.input,
                            &outputs.output,
                        )
                    }
                    .unwrap();
                    scratch
                })
                .join()
                .unwrap()
            });
            slot = Some(back);
            engine::after_tbn(&engine, command_buffer);
        });
        let mut scratch = slot.unwrap();
        // SAFETY: submit() waited on the fence.
        unsafe { scratch.retire() };
        let (tangents, indices, _) = engine::read_back(&engine, &outputs);
        let expected = tbn::Algorithm::Mikktspace
            .compute_cpu(&mesh, "sphere")
            .unwrap();
        assert_eq!(bits(&tangents), bits(&expected.tangents));
        assert_eq!(indices, expected.indices);
        drop(scratch);
        for buffer in upload.buffers {
            engine.destroy(buffer);
        }
        engine.destroy(outputs.buffer);
    }
    close_clean(engine, &[]);
}

#[test]
fn ten_thousand_meshes_with_one_scratch_allocate_nothing_per_mesh() {
    let Some(engine) = engine() else { return };
    {
        let core = pipelines(&engine);
        let mesh = tbn::generate::mirrored_torus(6, 4);
        let upload = engine::upload(&engine, &mesh, Layout::Separate);
        let outputs = engine::outputs(&engine, &upload.input);
        let mut scratch = scratch_for(&core, &mesh);
        let live = core.live_objects();
        assert_eq!(live, 2);
        let mut most = live;
        for mesh_number in 0..10_000 {
            engine.record_only(|command_buffer| {
                // SAFETY: valid buffers; the command buffer is never submitted, so the scratch
                // can be retired as soon as it is freed.
                unsafe {
                    core.record(
                        command_buffer,
                        &mut scratch,
                        Algorithm::Mikktspace,
                        &upload.input,
                        &outputs.output,
                    )
                }
                .unwrap();
            });
            // SAFETY: see above.
            unsafe { scratch.retire() };
            most = most.max(core.live_objects());
            if mesh_number % 2500 == 0 {
                // Some of them run, too.
                record_and_wait(
                    &engine,
                    &core,
                    &mut scratch,
                    Algorithm::Mikktspace,
                    &upload.input,
                    &outputs.output,
                );
            }
        }
        assert_eq!(most, live, "tbn allocated during a recording");
        let (tangents, _, _) = engine::read_back(&engine, &outputs);
        let expected = tbn::Algorithm::Mikktspace
            .compute_cpu(&mesh, "torus")
            .unwrap();
        assert_eq!(bits(&tangents), bits(&expected.tangents));
        drop(scratch);
        assert_eq!(core.live_objects(), 0);
        for buffer in upload.buffers {
            engine.destroy(buffer);
        }
        engine.destroy(outputs.buffer);
    }
    close_clean(engine, &[]);
}

/// The engine's vertex for the final-vertices test: 44 bytes, a colour and joints carried along.
const WORDS: usize = 11;

/// The engine's attributes of `mesh` as words per vertex: position, normal, uv, an RGBA8
/// colour, four u16 joints.
fn engine_vertices(mesh: &tbn::Mesh) -> Vec<[u32; WORDS]> {
    let normals = mesh.normals.as_ref().unwrap();
    (0..mesh.vertex_count())
        .map(|v| {
            let f = |x: f32| x.to_bits();
            let [p, n, uv] = [&mesh.positions[v][..], &normals[v][..], &mesh.uvs[v][..]];
            let colour = u32::from_le_bytes([v as u8, (v >> 8) as u8, 7, 255]);
            let joints = [
                (v % 7) as u32 | ((v % 5) as u32) << 16,
                (v % 3) as u32 | 9 << 16,
            ];
            [
                f(p[0]),
                f(p[1]),
                f(p[2]),
                f(n[0]),
                f(n[1]),
                f(n[2]),
                f(uv[0]),
                f(uv[1]),
                colour,
                joints[0],
                joints[1],
            ]
        })
        .collect()
}

#[test]
fn the_final_vertex_buffer_and_draw_written_on_the_gpu_equal_a_cpu_copy() {
    final_vertices_equal_a_cpu_copy(
        tbn::generate::mirrored_torus(20, 10),
        &[Algorithm::Mikktspace, Algorithm::Lengyel],
        &[true, false],
    );
}

/// 1M triangles with 60-byte final vertices: the destination (room for V + 3F vertices, about
/// 210 MB) is past lavapipe's maxStorageBufferRange (128 MiB), so the final pass binds it as
/// two windows, as every other pass binds its buffers. (Release build: scripts/test.)
#[test]
#[ignore]
fn million_triangles_final_vertices_past_one_storage_buffer_range() {
    final_vertices_equal_a_cpu_copy(
        tbn::generate::torus_with_triangles(1_000_000),
        &[Algorithm::Mikktspace],
        &[true],
    );
}

/// The final pass on `mesh` (vertex 7's normal zeroed, so tbn replaces it), for each algorithm
/// and layout (interleaved or separate streams), against what an engine would build on the CPU.
fn final_vertices_equal_a_cpu_copy(
    mut mesh: tbn::Mesh,
    algorithms: &[Algorithm],
    layouts: &[bool],
) {
    use tbn::gpu::{BufferRange, FinalVertices, VertexCopy};
    let Some(standalone) = common::gpu() else {
        return;
    };
    let Some(engine) = engine() else { return };
    {
        let core = pipelines(&engine);
        let mut normals = tbn::normals::input_normals(&mesh).into_owned();
        normals[7] = [0.0; 3]; // replaced by tbn: the final vertices get the replacement
        mesh.normals = Some(normals);
        let words = engine_vertices(&mesh);
        let usage = tbn::gpu::REQUIREMENTS.buffer_usage | vk::BufferUsageFlags::VERTEX_BUFFER;
        let local = vk::MemoryPropertyFlags::DEVICE_LOCAL;
        let whole = |b: &engine::Buffer| BufferRange {
            buffer: b.buffer,
            offset: 0,
            size: b.size,
        };
        for &algorithm in algorithms {
            let (expected, _) = standalone.compute(&mesh, algorithm, "torus").unwrap();
            let (v, f) = (mesh.vertex_count() as u32, mesh.triangle_count() as u32);
            let most = tbn::gpu::output_sizes(algorithm, v, f).tangents / 16;
            // What the engine would build on the CPU: each output vertex its source's words,
            // its tangent, and the normal tbn used where it replaced the input's.
            let unit_normals = tbn::normals::unit_normals(&mesh);
            let cpu: Vec<[u32; WORDS + 4]> = expected
                .source
                .iter()
                .zip(&expected.tangents)
                .map(|(&s, t)| {
                    let mut out = [0; WORDS + 4];
                    out[..WORDS].copy_from_slice(&words[s as usize]);
                    let normals = mesh.normals.as_ref().unwrap();
                    if tbn::math::normalized(normals[s as usize].into()).is_none() {
                        let n = unit_normals[s as usize];
                        out[3..6].copy_from_slice(&n.map(f32::to_bits));
                    }
                    out[WORDS..].copy_from_slice(&t.map(f32::to_bits));
                    out
                })
                .collect();
            for &interleaved in layouts {
                let indices = engine.device_buffer(
                    bytemuck::cast_slice(&mesh.indices),
                    usage | vk::BufferUsageFlags::INDEX_BUFFER,
                );
                let draw = engine.buffer(
                    20,
                    usage
                        | vk::BufferUsageFlags::INDIRECT_BUFFER
                        | vk::BufferUsageFlags::TRANSFER_SRC,
                    local,
                );
                // (words, first word) of each stream in the separate layout.
                let streams: &[(usize, usize)] = if interleaved {
                    &[(WORDS, 0)]
                } else {
                    &[(3, 0), (3, 3), (2, 6), (1, 8), (2, 9)]
                };
                let sources: Vec<engine::Buffer> = streams
                    .iter()
                    .map(|&(n, first)| {
                        let data: Vec<u32> = words
                            .iter()
                            .flat_map(|w| w[first..first + n].to_vec())
                            .collect();
                        engine.device_buffer(bytemuck::cast_slice(&data), usage)
                    })
                    .collect();
                // Interleaved: one 60-byte output vertex with the tangent last; separate: one
                // buffer per stream plus one for the tangents.
                let out_words: Vec<usize> = if interleaved {
                    vec![WORDS + 4]
                } else {
                    streams.iter().map(|&(n, _)| n).chain([4]).collect()
                };
                let destinations: Vec<engine::Buffer> = out_words
                    .iter()
                    .map(|&n| {
                        engine.buffer(
                            4 * n as u64 * most,
                            usage | vk::BufferUsageFlags::TRANSFER_SRC,
                            local,
                        )
                    })
                    .collect();
                let stream_of =
                    |b: &engine::Buffer, first: usize, stride: usize| tbn::gpu::VertexStream {
                        range: whole(b),
                        offset: 4 * first as u64,
                        stride: 4 * stride as u64,
                    };
                let source_stride = if interleaved { WORDS } else { 0 };
                let input = tbn::gpu::MeshInput {
                    vertex_count: v,
                    triangle_count: f,
                    indices: whole(&indices),
                    index_type: IndexType::U32,
                    uvs_v_down: false,
                    positions: if interleaved {
                        stream_of(&sources[0], 0, source_stride)
                    } else {
                        stream_of(&sources[0], 0, 3)
                    },
                    normals: if interleaved {
                        stream_of(&sources[0], 3, source_stride)
                    } else {
                        stream_of(&sources[1], 0, 3)
                    },
                    uvs: if interleaved {
                        stream_of(&sources[0], 6, source_stride)
                    } else {
                        stream_of(&sources[2], 0, 2)
                    },
                };
                let mut vertices = FinalVertices::default();
                for (k, &(n, _)) in streams.iter().enumerate() {
                    let out_stride = if interleaved { WORDS + 4 } else { n };
                    vertices.copies[k] = Some(VertexCopy {
                        source: whole(&sources[k]),
                        source_stride: 4 * n as u64,
                        destination: whole(&destinations[k]),
                        destination_stride: 4 * out_stride as u64,
                        words: n as u32,
                    });
                }
                vertices.tangents = Some(if interleaved {
                    stream_of(&destinations[0], WORDS, WORDS + 4)
                } else {
                    stream_of(&destinations[5], 0, 4)
                });
                vertices.normals = Some(if interleaved {
                    stream_of(&destinations[0], 3, WORDS + 4)
                } else {
                    stream_of(&destinations[1], 0, 3)
                });
                vertices.draw = Some(whole(&draw));
                let mut outputs = engine::outputs(&engine, &input);
                outputs.output.vertices = Some(vertices);
                let mut scratch = scratch_for(&core, &mesh);
                record_and_wait(
                    &engine,
                    &core,
                    &mut scratch,
                    algorithm,
                    &input,
                    &outputs.output,
                );
                let count = expected.tangents.len();
                let read = |b: &engine::Buffer, n: usize| -> Vec<u32> {
                    bytemuck::pod_collect_to_vec(&engine.read(b, 0, 4 * (n * count) as u64))
                };
                let case = format!("{algorithm:?}, interleaved {interleaved}");
                if interleaved {
                    assert_eq!(read(&destinations[0], WORDS + 4), cpu.concat(), "{case}");
                } else {
                    let mut first = 0;
                    for (k, &n) in out_words.iter().enumerate() {
                        let column: Vec<u32> = cpu
                            .iter()
                            .flat_map(|w| w[first..first + n].to_vec())
                            .collect();
                        assert_eq!(read(&destinations[k], n), column, "{case}: stream {k}");
                        first += n;
                    }
                }
                let draw_words: Vec<u32> = bytemuck::pod_collect_to_vec(&engine.read(&draw, 0, 20));
                assert_eq!(draw_words, [3 * f, 1, 0, 0, 0], "{case}");
                drop(scratch);
                for b in
                    sources
                        .into_iter()
                        .chain(destinations)
                        .chain([indices, draw, outputs.buffer])
                {
                    engine.destroy(b);
                }
            }
        }
    }
    close_clean(engine, &[]);
}

#[test]
fn packed_tangents_written_on_the_gpu_have_the_cpu_encoders_bits() {
    use tbn::gpu::{BufferRange, FinalVertices};
    use tbn::packing::TangentFormat;
    let Some(engine) = engine() else { return };
    {
        let core = pipelines(&engine);
        let mut mesh = tbn::generate::mirrored_torus(20, 10);
        let mut normals = tbn::normals::input_normals(&mesh).into_owned();
        normals[7] = [0.0; 3]; // the QTangent frame is made with tbn's replacement
        mesh.normals = Some(normals);
        let unit_normals = tbn::normals::unit_normals(&mesh);
        let upload = engine::upload(&engine, &mesh, Layout::Interleaved);
        let usage = tbn::gpu::REQUIREMENTS.buffer_usage | vk::BufferUsageFlags::TRANSFER_SRC;
        for algorithm in [Algorithm::Mikktspace, Algorithm::Lengyel] {
            let expected = algorithm.compute_cpu(&mesh, "torus").unwrap();
            let (v, f) = (mesh.vertex_count() as u32, mesh.triangle_count() as u32);
            // Room for the most output vertices there can be.
            let most = tbn::gpu::output_sizes(algorithm, v, f).tangents as usize / 16;
            for format in TangentFormat::ALL {
                // Each packed tangent at word 1 of a 3-word vertex (QTangent and snorm16 fill
                // two words, the others one or, for float, a 5-word vertex).
                let stride = format.words() + 1;
                let destination = engine.buffer(
                    4 * (stride * most) as u64,
                    usage,
                    vk::MemoryPropertyFlags::DEVICE_LOCAL,
                );
                let mut outputs = engine::outputs(&engine, &upload.input);
                outputs.output.vertices = Some(FinalVertices {
                    tangents: Some(tbn::gpu::VertexStream {
                        range: BufferRange {
                            buffer: destination.buffer,
                            offset: 0,
                            size: destination.size,
                        },
                        offset: 4,
                        stride: 4 * stride as u64,
                    }),
                    tangent_format: format,
                    ..FinalVertices::default()
                });
                let mut scratch = scratch_for(&core, &mesh);
                record_and_wait(
                    &engine,
                    &core,
                    &mut scratch,
                    algorithm,
                    &upload.input,
                    &outputs.output,
                );
                let words: Vec<u32> =
                    bytemuck::pod_collect_to_vec(&engine.read(&destination, 0, destination.size));
                for (i, (&source, &tangent)) in
                    expected.source.iter().zip(&expected.tangents).enumerate()
                {
                    let cpu = format.encode(tangent, unit_normals[source as usize]);
                    let gpu = &words[i * stride + 1..i * stride + 1 + format.words()];
                    assert_eq!(
                        gpu,
                        &cpu[..format.words()],
                        "{algorithm:?} {format:?} vertex {i}"
                    );
                }
                drop(scratch);
                engine.destroy(destination);
                engine.destroy(outputs.buffer);
            }
        }
        for buffer in upload.buffers {
            engine.destroy(buffer);
        }
    }
    close_clean(engine, &[]);
}
