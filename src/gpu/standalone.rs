//! The standalone path: tbn's own buffers, command buffer and fence around
//! [`TangentPipelines::record`]'s passes, for the command line and the tests.

use super::buffers::output_sizes;
use super::buffers::BufferRange;
use super::buffers::VertexStream;
use super::buffers::{MeshInput, MeshOutput, OutputSizes};
use super::core::{TangentPipelines, REQUIREMENTS};
use super::info::{InfoHeader, INFO_WORDS};
use super::memory::Allocation;
use super::scratch::{Scratch, ScratchCapacity};
use super::shared::{Recorded, Shared};
use super::testing::FaultPoint;
use super::testing::{Faults, LimitOverrides};
use super::timings::stage_names;
use super::vulkan::vulkan_error;

/// Timestamps of a run: before the upload, one per stage start, after the passes, after the
/// download.
const TIMESTAMPS: u32 = super::passes::STAGES as u32 + 3;
use super::timings::GpuTimings;
use super::timings::StageTime;
use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::normals::input_normals;
use crate::tangents::{Stats, Tangents};
use crate::Algorithm;
use ash::vk;
use std::time::Instant;

/// The standalone path's own buffers, pools and fence for one run; destroyed in `Drop`.
struct Standalone<'a> {
    owner: &'a Shared,
    /// (device buffer, staging buffer if any): indices, positions, uvs, normals, then
    /// tangents, indices out, info.
    buffers: Vec<(Allocation, Option<Allocation>)>,
    pool: vk::CommandPool,
    query_pool: vk::QueryPool,
    fence: vk::Fence,
}

impl Drop for Standalone<'_> {
    fn drop(&mut self) {
        let device = &self.owner.device;
        // SAFETY: the objects are ours; the run waited for its fence (or never submitted).
        unsafe {
            device.destroy_fence(self.fence, None);
            device.destroy_query_pool(self.query_pool, None);
            device.destroy_command_pool(self.pool, None);
        }
        for (buffer, staging) in self.buffers.drain(..) {
            self.owner.free(buffer);
            if let Some(staging) = staging {
                self.owner.free(staging);
            }
        }
    }
}

/// What [`Standalone::read_back`] read.
struct ReadBack {
    tangents: Tangents,
    /// The eight timestamps, if written.
    ticks: Option<[u64; 8]>,
}

/// What [`Standalone::record`] records.
struct RunRecording<'a> {
    command_buffer: vk::CommandBuffer,
    algorithm: Algorithm,
    /// The buffers are host-visible (no staging copies).
    direct: bool,
    /// Write timestamps (the queue has them).
    timestamps: bool,
    input: &'a MeshInput,
    output: &'a MeshOutput,
    overrides: &'a LimitOverrides,
}

impl Standalone<'_> {
    /// One buffer per input (`inputs`) and output (`sizes`): device-local and host-visible when
    /// `direct`, else device-local with a host-visible staging buffer.
    fn allocate_buffers(
        &mut self,
        inputs: &[&[u8]; 4],
        sizes: &OutputSizes,
        direct: bool,
        faults: &Faults,
    ) -> Result<()> {
        let shared = self.owner;
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let usage = REQUIREMENTS.buffer_usage
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::TRANSFER_SRC;
        for size in
            inputs
                .iter()
                .map(|b| b.len() as u64)
                .chain([sizes.tangents, sizes.indices, sizes.info])
        {
            let pair = if direct {
                (
                    shared.allocate(
                        size,
                        usage,
                        vk::MemoryPropertyFlags::DEVICE_LOCAL | host,
                        faults,
                    )?,
                    None,
                )
            } else {
                let device_buffer =
                    shared.allocate(size, usage, vk::MemoryPropertyFlags::DEVICE_LOCAL, faults)?;
                self.buffers.push((device_buffer, None));
                let staging = shared.allocate(
                    size,
                    vk::BufferUsageFlags::TRANSFER_SRC | vk::BufferUsageFlags::TRANSFER_DST,
                    host,
                    faults,
                )?;
                let (device_buffer, _) = self.buffers.pop().expect("just pushed");
                (device_buffer, Some(staging))
            };
            self.buffers.push(pair);
        }
        Ok(())
    }

    /// The command pool, timestamp queries and fence of the run, and its command buffer.
    fn create_commands(&mut self, queue_family: u32) -> Result<vk::CommandBuffer> {
        let device = &self.owner.device;
        let pool_info = vk::CommandPoolCreateInfo::default().queue_family_index(queue_family);
        let query_info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(TIMESTAMPS);
        // SAFETY: valid create infos; the objects are destroyed with `run`.
        unsafe {
            self.pool = device
                .create_command_pool(&pool_info, None)
                .map_err(|e| vulkan_error("vkCreateCommandPool", e))?;
            self.query_pool = device
                .create_query_pool(&query_info, None)
                .map_err(|e| vulkan_error("vkCreateQueryPool", e))?;
            self.fence = device
                .create_fence(&vk::FenceCreateInfo::default(), None)
                .map_err(|e| vulkan_error("vkCreateFence", e))?;
        }
        let allocate_info = vk::CommandBufferAllocateInfo::default()
            .command_pool(self.pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool is ours; the command buffer is freed with it.
        let command_buffer = unsafe { device.allocate_command_buffers(&allocate_info) }
            .map_err(|e| vulkan_error("vkAllocateCommandBuffers", e))?[0];
        Ok(command_buffer)
    }

    /// The output buffer `i` as the host reads it: its staging buffer, or itself when direct.
    fn host_side(&self, i: usize) -> Allocation {
        self.buffers[i].1.unwrap_or(self.buffers[i].0)
    }

    /// Reads the results back once the fence has signalled: the info header (refusing a mesh
    /// the GPU's input check found invalid), tangents, indices and split sources, and the
    /// timestamps if they were written.
    fn read_back(&self, vertices: u32, triangles: u32, timestamps: bool) -> Result<ReadBack> {
        let device = &self.owner.device;
        // The first `count` items of a mapped buffer, straight into their final type.
        fn read<T: bytemuck::Pod>(buffer: &Allocation, count: usize) -> Vec<T> {
            let mut out = vec![T::zeroed(); count];
            let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut out);
            // SAFETY: the fence has signalled and the barriers made the writes host-visible;
            // the mapping holds at least `count` items.
            unsafe {
                std::ptr::copy_nonoverlapping(buffer.mapped, bytes.as_mut_ptr(), bytes.len())
            };
            out
        }
        let read_words = |i: usize, words: usize| -> Vec<u32> { read(&self.host_side(i), words) };
        let header = InfoHeader::decode(&read(&self.host_side(6), 1)[0], vertices);
        if let Some(problem) = header.problem {
            return Err(Error::InvalidMesh {
                context: "the GPU's input check".into(),
                problem,
            });
        }
        let splits = header.split_vertices as usize;
        // The tangents, the source map and the indices read back.
        crate::ensure_memory(
            4 * (5 * (vertices as usize + splits) + 3 * triangles as usize),
            "reading the results back from the device",
        )?;
        let info = read_words(6, INFO_WORDS + splits);
        let tangents: Vec<[f32; 4]> = read(&self.host_side(4), vertices as usize + splits);
        let indices = read_words(5, 3 * triangles as usize);
        let ticks = match timestamps {
            true => {
                let mut ticks = [0u64; 8];
                // SAFETY: the queries were reset and written in the completed command buffer.
                unsafe {
                    device.get_query_pool_results(
                        self.query_pool,
                        0,
                        &mut ticks,
                        vk::QueryResultFlags::TYPE_64,
                    )
                }
                .ok()
                .map(|_| ticks)
            }
            false => None,
        };
        let mut source: Vec<u32> = (0..vertices).collect();
        source.extend_from_slice(&info[INFO_WORDS..INFO_WORDS + splits]);
        let stats = Stats {
            triangles: triangles as usize,
            vertices_in: vertices as usize,
            vertices_out: vertices as usize + splits,
            split_vertices: splits,
            degenerate_faces: header.degenerate_faces as usize,
            mirrored_faces: header.mirrored_faces as usize,
            fallback_vertices: header.fallback_vertices as usize,
        };
        let tangents = Tangents {
            morph_targets: Vec::new(),
            tangents,
            indices,
            source,
            fallback: Vec::new(),
            stats,
        };
        Ok(ReadBack { tangents, ticks })
    }

    /// Records the run into `recording.command_buffer` (begun here, left recording): the staging
    /// copies in, the passes, and the barriers and copies that make the outputs host-visible.
    ///
    /// # Safety
    /// The command buffer is this run's, not in use; the buffers, `scratch` and the query pool
    /// live until the command buffer has completed.
    unsafe fn record(&self, recording: &RunRecording, scratch: &mut Scratch) -> Result<Recorded> {
        let device = &self.owner.device;
        let command_buffer = recording.command_buffer;
        let timestamps = recording.timestamps.then_some((self.query_pool, 1));
        let barrier = |src: vk::AccessFlags, dst: vk::AccessFlags| {
            [vk::MemoryBarrier::default()
                .src_access_mask(src)
                .dst_access_mask(dst)]
        };
        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
            device
                .begin_command_buffer(
                    command_buffer,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .map_err(|e| vulkan_error("vkBeginCommandBuffer", e))?;
            if recording.timestamps {
                device.cmd_reset_query_pool(command_buffer, self.query_pool, 0, 8);
                device.cmd_write_timestamp(
                    command_buffer,
                    vk::PipelineStageFlags::TOP_OF_PIPE,
                    self.query_pool,
                    0,
                );
            }
            if recording.direct {
                // Host writes to coherent memory before vkQueueSubmit are visible to the device
                // without a barrier (the submit's implicit host-write ordering).
            } else {
                for (device_buffer, staging) in &self.buffers[..4] {
                    let staging = staging.expect("staging path");
                    device.cmd_copy_buffer(
                        command_buffer,
                        staging.buffer,
                        device_buffer.buffer,
                        &[vk::BufferCopy::default().size(staging.size)],
                    );
                }
                // Barrier: the staging copies must land before the passes read the inputs.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    vk::PipelineStageFlags::TRANSFER,
                    compute,
                    vk::DependencyFlags::empty(),
                    &barrier(
                        vk::AccessFlags::TRANSFER_WRITE,
                        vk::AccessFlags::SHADER_READ,
                    ),
                    &[],
                    &[],
                );
            }
            let recorded = self.owner.record_with(
                command_buffer,
                scratch,
                recording.algorithm,
                recording.input,
                recording.output,
                recording.overrides,
                timestamps,
            )?;
            if recording.direct {
                // Barrier: the passes' writes to the outputs must be visible to host reads after the fence.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &barrier(vk::AccessFlags::SHADER_WRITE, vk::AccessFlags::HOST_READ),
                    &[],
                    &[],
                );
            } else {
                // Barrier: the passes' writes must land before the copies back to staging read them.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::DependencyFlags::empty(),
                    &barrier(
                        vk::AccessFlags::SHADER_WRITE,
                        vk::AccessFlags::TRANSFER_READ,
                    ),
                    &[],
                    &[],
                );
                for (device_buffer, staging) in &self.buffers[4..] {
                    let staging = staging.expect("staging path");
                    device.cmd_copy_buffer(
                        command_buffer,
                        device_buffer.buffer,
                        staging.buffer,
                        &[vk::BufferCopy::default().size(staging.size)],
                    );
                }
                // Barrier: the copies into staging must be visible to host reads after the fence.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::PipelineStageFlags::HOST,
                    vk::DependencyFlags::empty(),
                    &barrier(vk::AccessFlags::TRANSFER_WRITE, vk::AccessFlags::HOST_READ),
                    &[],
                    &[],
                );
            }
            if recording.timestamps {
                device.cmd_write_timestamp(
                    command_buffer,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    self.query_pool,
                    7,
                );
            }
            Ok(recorded)
        }
    }
}

impl TangentPipelines {
    /// The standalone path: uploads a validated mesh into tbn's own buffers, records the passes
    /// with [`TangentPipelines::record`]'s machinery, submits on `queue`, waits, and downloads
    /// the result. `timestamp_period` is `None` when the queue has no timestamps.
    pub(crate) fn run(
        &self,
        algorithm: Algorithm,
        queue: vk::Queue,
        queue_family: u32,
        timestamp_period: Option<f32>,
        mesh: &Mesh,
        overrides: &LimitOverrides,
    ) -> Result<(Tangents, GpuTimings)> {
        let started = Instant::now();
        let shared = &*self.shared;
        let device = &shared.device;
        let faults = Faults {
            plan: overrides.fault,
            budget: overrides.device_memory,
            ..Faults::default()
        };
        let vertices = mesh.vertex_count() as u32;
        let triangles = mesh.triangle_count() as u32;
        let normals = input_normals(mesh);
        let inputs: [&[u8]; 4] = [
            bytemuck::cast_slice(&mesh.indices),
            bytemuck::cast_slice(&mesh.positions),
            bytemuck::cast_slice(&mesh.uvs),
            bytemuck::cast_slice(&normals),
        ];
        let sizes = output_sizes(algorithm, vertices, triangles);
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let direct = !overrides.force_staging
            && shared
                .memory_type(u32::MAX, vk::MemoryPropertyFlags::DEVICE_LOCAL | host)
                .is_some();
        let mut run = Standalone {
            owner: shared,
            buffers: Vec::new(),
            pool: vk::CommandPool::null(),
            query_pool: vk::QueryPool::null(),
            fence: vk::Fence::null(),
        };
        run.allocate_buffers(&inputs, &sizes, direct, &faults)?;
        let command_buffer = run.create_commands(queue_family)?;
        let upload_started = Instant::now();
        for (i, bytes) in inputs.iter().enumerate() {
            // SAFETY: `mapped` covers at least `bytes.len()` bytes of host-coherent memory that
            // the device is not using (nothing is submitted yet).
            unsafe {
                std::ptr::copy_nonoverlapping(bytes.as_ptr(), run.host_side(i).mapped, bytes.len())
            };
        }
        let host_upload = upload_started.elapsed().as_secs_f64() * 1e3;

        let range = |i: usize| BufferRange {
            buffer: run.buffers[i].0.buffer,
            offset: 0,
            size: run.buffers[i].0.size,
        };
        let stream = |i: usize, floats: u64| VertexStream {
            range: range(i),
            offset: 0,
            stride: 4 * floats,
        };
        let input = MeshInput {
            vertex_count: vertices,
            triangle_count: triangles,
            indices: range(0),
            positions: stream(1, 3),
            uvs: stream(2, 2),
            normals: stream(3, 3),
            index_type: super::IndexType::U32,
            uvs_v_down: false,
        };
        let output = MeshOutput {
            tangents: range(4),
            indices: range(5),
            info: range(6),
            vertices: None,
        };
        let mut scratch = Scratch::new(
            &self.shared,
            ScratchCapacity {
                algorithm,
                vertices,
                triangles,
            },
            &faults,
        )?;
        let recording = RunRecording {
            command_buffer,
            algorithm,
            direct,
            timestamps: timestamp_period.is_some(),
            input: &input,
            output: &output,
            overrides,
        };
        // SAFETY: our own command buffer; every object lives until the fence has signalled
        // (`scratch` and `run` are dropped after the wait).
        let recorded = unsafe { run.record(&recording, &mut scratch) }?;
        let submitted = (|| {
            // SAFETY: the command buffer is recording (begun by `record`).
            unsafe { device.end_command_buffer(command_buffer) }
                .map_err(|e| vulkan_error("vkEndCommandBuffer", e))?;
            faults.check(FaultPoint::Submit, 0, "vkQueueSubmit")?;
            let command_buffers = [command_buffer];
            let submit = [vk::SubmitInfo::default().command_buffers(&command_buffers)];
            // SAFETY: the command buffer has ended; the fence is ours and unsignalled.
            unsafe { device.queue_submit(queue, &submit, run.fence) }
                .map_err(|e| vulkan_error("vkQueueSubmit", e))
        })();
        let waited = submitted.and_then(|()| {
            // SAFETY: the fence is ours and was submitted just now.
            unsafe { device.wait_for_fences(&[run.fence], true, u64::MAX) }
                .map_err(|e| vulkan_error("vkWaitForFences", e))
        });
        // SAFETY: the command buffer completed (the fence signalled), was never submitted, or
        // the device is lost, after which nothing it ran is pending.
        unsafe { scratch.retire() };
        waited?;
        faults.check(FaultPoint::Wait, 0, "vkWaitForFences")?;

        let download_started = Instant::now();
        let ReadBack { tangents, ticks } =
            run.read_back(vertices, triangles, timestamp_period.is_some())?;
        let host_download = download_started.elapsed().as_secs_f64() * 1e3;
        let Recorded {
            dispatches,
            windows,
        } = recorded;
        drop(scratch);
        drop(run);

        let ms = |a: usize, b: usize| {
            ticks
                .zip(timestamp_period)
                .map(|(t, period)| t[b].wrapping_sub(t[a]) as f64 * period as f64 / 1e6)
        };
        Ok((
            tangents,
            GpuTimings {
                upload: host_upload + ms(0, 1).unwrap_or(0.0),
                stages: stage_names(algorithm)
                    .iter()
                    .enumerate()
                    .filter_map(|(k, &name)| {
                        ms(k + 1, k + 2).map(|milliseconds| StageTime { name, milliseconds })
                    })
                    .collect(),
                download: host_download + ms(6, 7).unwrap_or(0.0),
                total: started.elapsed().as_secs_f64() * 1e3,
                dispatches,
                windows,
            },
        ))
    }
}
