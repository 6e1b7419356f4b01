//! Recording the passes: the checks before anything is recorded, the descriptor writes and the
//! passes with their barriers.

use super::bindings::{lay_out, BindingLayout, Params, ScratchRanges, WindowLimits};
use super::buffers::{output_sizes, BufferRange, MeshInput, MeshOutput};
use super::final_vertices::FinalPlan;
use super::passes::{Items, Pass, Step, PASSES};
use super::scratch::Scratch;
use super::scratch::ScratchLayout;
use super::shared::{Recorded, Shared};
use super::testing::LimitOverrides;
use super::vulkan::{dispatch_in_chunks, CHUNK, PARTS};
use crate::error::{Error, MeshProblem, Result};
use crate::Algorithm;
use ash::vk;
use std::sync::Arc;

impl Shared {
    /// [`TangentPipelines::record`] with limit overrides, fault injection and timestamps.
    ///
    /// # Safety
    /// As for [`TangentPipelines::record`]; `timestamps`, if given, is a pool of at least
    /// `first + 1 +` the algorithm's stage count timestamp queries, reset before this command
    /// buffer runs.
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn record_with(
        &self,
        command_buffer: vk::CommandBuffer,
        scratch: &mut Scratch,
        algorithm: Algorithm,
        input: &MeshInput,
        output: &MeshOutput,
        overrides: &LimitOverrides,
        timestamps: Option<(vk::QueryPool, u32)>,
    ) -> Result<Recorded> {
        let vertices = input.vertex_count as u64;
        let faces = input.triangle_count as u64;
        if vertices == 0 || faces == 0 {
            return Err(Error::InvalidMesh {
                context: "the GPU mesh".into(),
                problem: MeshProblem::NoTriangles,
            });
        }
        let max_range = overrides
            .max_storage_buffer_range
            .map_or(self.limits.max_storage_buffer_range, |r| {
                r.min(self.limits.max_storage_buffer_range)
            }) as u64;
        let alignment = self.limits.min_storage_buffer_offset_alignment.max(4);
        let window_bytes = max_range / 256 * 256;
        if window_bytes == 0 {
            return Err(Error::Gpu(format!(
                "maxStorageBufferRange {max_range} is too small"
            )));
        }
        let max_groups = overrides
            .max_work_group_count
            .map_or(self.limits.max_compute_work_group_count[0], |g| {
                g.min(self.limits.max_compute_work_group_count[0])
            })
            .max(1) as u64;
        let layout = ScratchLayout::new(algorithm, vertices, faces);
        self.check_recording(scratch, algorithm, faces, &layout)?;
        let scratch_ranges = ScratchRanges {
            vertex: BufferRange {
                buffer: scratch.buffer,
                offset: 0,
                size: 4 * layout.vertex_words,
            },
            face: BufferRange {
                buffer: scratch.buffer,
                offset: scratch.face_offset,
                size: 4 * layout.face_words,
            },
        };
        let vertex_scratch = scratch_ranges.vertex;
        let sizes = output_sizes(algorithm, input.vertex_count, input.triangle_count);
        let limits = WindowLimits {
            alignment,
            window_bytes,
        };
        let bound = lay_out(input, output, scratch_ranges, &sizes, limits, |buffer| {
            // SAFETY: a non-null buffer of this device (caller's contract).
            unsafe { self.device.get_buffer_memory_requirements(buffer) }.size
        })?;
        let BindingLayout {
            descriptors,
            mut params,
            window_counts,
            windows_needed,
        } = bound;
        params.reverse_rows = u32::from(overrides.reverse_adjacency_rows);
        let infos: Vec<[vk::DescriptorBufferInfo; PARTS]> = descriptors
            .iter()
            .map(|parts| {
                parts.map(|(buffer, offset, range)| {
                    vk::DescriptorBufferInfo::default()
                        .buffer(buffer)
                        .offset(offset)
                        .range(range)
                })
            })
            .collect();

        let final_plan = match &output.vertices {
            Some(vertices) => Some(FinalPlan::new(
                input,
                output,
                vertices,
                &vertex_scratch,
                // The most output vertices the algorithm can make.
                sizes.tangents / 16,
                limits,
            )?),
            None => None,
        };
        let pipelines = self.pipelines_for(&window_counts)?;

        let recording = Recording {
            command_buffer,
            set: scratch.set,
            final_sets: &scratch.final_sets,
            vertex_scratch,
            pipelines: &pipelines,
            algorithm,
            params,
            vertices,
            faces,
            max_groups,
            final_plan: final_plan.as_ref(),
            timestamps,
        };
        // SAFETY: the scratch is not pending, so its sets are not in use; the command buffer is
        // recording and the buffers are valid (caller's contract).
        let dispatches = unsafe {
            self.write_descriptor_sets(&recording, &infos);
            self.record_passes(&recording)
        };
        scratch.pending = true;
        Ok(Recorded {
            dispatches,
            windows: windows_needed,
        })
    }

    /// What [`Shared::record_with`] refuses before recording anything: pipelines built without
    /// the algorithm, a mesh past mikktspace's corner limit, and a scratch of other pipelines,
    /// still pending or too small for `layout`.
    fn check_recording(
        &self,
        scratch: &Scratch,
        algorithm: Algorithm,
        faces: u64,
        layout: &ScratchLayout,
    ) -> Result<()> {
        let recipe = &algorithm.descriptor().gpu;
        if PASSES.iter().any(|(pass, _)| {
            recipe.uses(*pass) && self.pipelines[*pass as usize] == vk::Pipeline::null()
        }) {
            return Err(Error::Usage(format!(
                "these pipelines were built without {}",
                algorithm.name()
            )));
        }
        if 3 * faces > recipe.corner_limit {
            return Err(Error::InvalidMesh {
                context: "the GPU mesh".into(),
                problem: MeshProblem::TooLarge {
                    count: 3 * faces as usize,
                    limit: recipe.corner_limit as usize,
                },
            });
        }
        if !std::ptr::eq(Arc::as_ptr(&scratch.shared), self) {
            return Err(Error::Usage(
                "the scratch was made by other pipelines".into(),
            ));
        }
        if scratch.pending {
            return Err(Error::Usage(
                "the scratch is still pending: retire it once its command buffer has completed"
                    .into(),
            ));
        }
        if layout.vertex_words > scratch.vertex_words || layout.face_words > scratch.face_words {
            return Err(Error::InvalidArgument(format!(
                "the scratch holds {} + {} words, this mesh needs {} + {}",
                scratch.vertex_words, scratch.face_words, layout.vertex_words, layout.face_words
            )));
        }
        Ok(())
    }

    /// Writes the descriptor sets of `recording`: the final pass's, if any, and the main set's
    /// `infos` (one array of windows per binding).
    ///
    /// # Safety
    /// The sets are not in use (the scratch is not pending) and the buffers are valid.
    unsafe fn write_descriptor_sets(
        &self,
        recording: &Recording,
        infos: &[[vk::DescriptorBufferInfo; PARTS]],
    ) {
        let device = &self.device;
        let set = recording.set;
        if let Some(plan) = recording.final_plan {
            // SAFETY: the scratch's own sets of the final pass's layout, not in use (the scratch
            // is not pending); the buffers are valid (caller's contract).
            unsafe {
                self.final_pass
                    .write_sets(device, plan, recording.final_sets)
            };
        }
        let writes: Vec<vk::WriteDescriptorSet> = infos
            .iter()
            .enumerate()
            .map(|(b, info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(set)
                    .dst_binding(b as u32)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .buffer_info(info)
            })
            .collect();
        // SAFETY: the set is the scratch's and not in use (it is not pending); the buffers are
        // valid (caller's contract).
        unsafe { device.update_descriptor_sets(&writes, &[]) };
    }

    /// Records the scratch fill, every pass of `recording.algorithm` with the barrier after each,
    /// the final vertices if any and the timestamps; returns the dispatches recorded.
    ///
    /// # Safety
    /// The command buffer is recording; its buffers, the scratch and the sets written by
    /// [`Shared::write_descriptor_sets`] stay alive until the commands complete.
    unsafe fn record_passes(&self, recording: &Recording) -> u32 {
        let Recording {
            command_buffer,
            set,
            final_sets,
            vertex_scratch,
            pipelines,
            algorithm,
            params,
            vertices,
            faces,
            max_groups,
            final_plan,
            timestamps,
        } = *recording;
        let device = &self.device;
        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        let barrier = |src: vk::AccessFlags, dst: vk::AccessFlags| {
            [vk::MemoryBarrier::default()
                .src_access_mask(src)
                .dst_access_mask(dst)]
        };
        let shader_rw = vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE;
        let timestamp = |query: u32| {
            if let Some((pool, first)) = timestamps {
                // SAFETY: the command buffer is recording and the query was reset (caller).
                unsafe {
                    device.cmd_write_timestamp(
                        command_buffer,
                        vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                        pool,
                        first + query,
                    )
                };
            }
        };
        let chunks = (vertices + 1).div_ceil(CHUNK);
        let mut dispatches = 0u32;
        // SAFETY: recording into the caller's command buffer with its buffers and the scratch,
        // which stay alive until the commands complete (caller's contract); every barrier
        // states its hazard.
        unsafe {
            // Barrier: earlier work on the scratch has completed (it was retired), but the fill
            // below must land before the passes accumulate into the zeroed counters.
            device.cmd_fill_buffer(
                command_buffer,
                vertex_scratch.buffer,
                0,
                vertex_scratch.size,
                0,
            );
            device.cmd_pipeline_barrier(
                command_buffer,
                vk::PipelineStageFlags::TRANSFER,
                compute,
                vk::DependencyFlags::empty(),
                &barrier(vk::AccessFlags::TRANSFER_WRITE, shader_rw),
                &[],
                &[],
            );
            device.cmd_bind_descriptor_sets(
                command_buffer,
                vk::PipelineBindPoint::COMPUTE,
                self.pipeline_layout,
                0,
                &[set],
                &[],
            );
            timestamp(0);
            let mut pass = |pass: Pass, items: u64, which: u32| {
                dispatches += self.dispatch(
                    command_buffer,
                    pipelines[pass as usize],
                    items,
                    max_groups,
                    Params { which, ..params },
                );
                // Barrier: each pass reads (or atomically updates) what the previous one wrote.
                device.cmd_pipeline_barrier(
                    command_buffer,
                    compute,
                    compute,
                    vk::DependencyFlags::empty(),
                    &barrier(vk::AccessFlags::SHADER_WRITE, shader_rw),
                    &[],
                    &[],
                );
            };
            let scan = |pass: &mut dyn FnMut(Pass, u64, u32), which: u32| {
                pass(Pass::ScanChunks, chunks, which);
                pass(Pass::ScanTotals, 1, which);
                pass(Pass::ScanAdd, chunks, which);
            };
            pass(Pass::CountCorners, 3 * faces, 0);
            scan(&mut pass, 0);
            pass(Pass::ScatterCorners, 3 * faces, 0);
            pass(Pass::SortNormals, vertices, 0);
            let recipe = &algorithm.descriptor().gpu;
            let count = |items: Items| match items {
                Items::Vertices => vertices,
                Items::Faces => faces,
                Items::Corners => 3 * faces,
            };
            let mut stage = 0;
            for step in recipe.steps {
                match *step {
                    Step::Pass(p, items, which) => pass(p, count(items), which),
                    Step::Scan(which) => scan(&mut pass, which),
                    Step::Stage(_) => {
                        stage += 1;
                        timestamp(stage);
                    }
                }
            }
            let last = (recipe.last.0, count(recipe.last.1));
            // No barrier after the last pass (or the final vertices): the caller's barrier follows
            // (see the contract).
            dispatches += self.dispatch(
                command_buffer,
                pipelines[last.0 as usize],
                last.1,
                max_groups,
                params,
            );
            if let Some(plan) = final_plan {
                dispatches +=
                    self.final_pass
                        .record(device, command_buffer, plan, final_sets, max_groups);
            }
            timestamp(stage + 1);
        }
        dispatches
    }

    /// Records a pass (its `pipeline`) over `items` items in dispatches of at most `max_groups`
    /// workgroups; the dispatches of one pass touch disjoint items, so they need no barrier
    /// between them.
    ///
    /// # Safety
    /// `command_buffer` must be recording, with the descriptor set bound.
    pub(super) unsafe fn dispatch(
        &self,
        command_buffer: vk::CommandBuffer,
        pipeline: vk::Pipeline,
        items: u64,
        max_groups: u64,
        params: Params,
    ) -> u32 {
        // SAFETY: guaranteed by the caller (see above).
        unsafe {
            self.device
                .cmd_bind_pipeline(command_buffer, vk::PipelineBindPoint::COMPUTE, pipeline);
            dispatch_in_chunks(
                &self.device,
                command_buffer,
                self.pipeline_layout,
                items,
                max_groups,
                |base, count| Params {
                    base,
                    count,
                    ..params
                },
            )
        }
    }
}

/// What [`Shared::record_passes`] records: the command buffer, the scratch's sets, the
/// pipelines specialised for the layout, and the mesh's counts.
#[derive(Clone, Copy)]
struct Recording<'a> {
    command_buffer: vk::CommandBuffer,
    set: vk::DescriptorSet,
    final_sets: &'a [vk::DescriptorSet],
    vertex_scratch: BufferRange,
    pipelines: &'a [vk::Pipeline],
    algorithm: Algorithm,
    params: Params,
    vertices: u64,
    faces: u64,
    max_groups: u64,
    final_plan: Option<&'a FinalPlan>,
    timestamps: Option<(vk::QueryPool, u32)>,
}
