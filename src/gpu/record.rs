//! Recording the passes: the checks before anything is recorded, the descriptor writes and the
//! passes with their barriers.

use super::bindings::{Binding, Params, FLAG_INDICES_U16, FLAG_UV_V_DOWN};
use super::buffers::{output_sizes, BufferRange, IndexType, MeshInput, MeshOutput, VertexStream};
use super::core::{Recorded, Shared};
use super::final_vertices::FinalPlan;
use super::pipelines::{
    dispatch_in_chunks, Pass, WindowCounts, BINDINGS, CHUNK, PARTS, PASSES, USUAL,
};
use super::scratch::Scratch;
use super::scratch::ScratchLayout;
use super::testing::LimitOverrides;
use crate::error::{Error, Result};
use crate::Algorithm;
use ash::vk;
use std::sync::Arc;

impl Shared {
    /// [`TangentPipelines::record`] with limit overrides, fault injection and timestamps.
    ///
    /// # Safety
    /// As for [`TangentPipelines::record`]; `timestamps`, if given, is a pool of at least
    /// `first + 6` timestamp queries, reset before this command buffer runs.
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
            return Err(Error::Usage("a mesh needs at least one triangle".into()));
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
        if PASSES.iter().any(|(pass, _)| {
            pass.used_by(algorithm) && self.pipelines[*pass as usize] == vk::Pipeline::null()
        }) {
            return Err(Error::Usage(format!(
                "these pipelines were built without {}",
                algorithm.name()
            )));
        }
        if algorithm == Algorithm::Mikktspace && 3 * faces > crate::mikktspace::GROUP_ID as u64 {
            return Err(Error::Usage(format!(
                "mikktspace handles at most {} corners per mesh",
                crate::mikktspace::GROUP_ID
            )));
        }
        let layout = ScratchLayout::new(algorithm, vertices, faces);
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
            return Err(Error::Usage(format!(
                "the scratch holds {} + {} words, this mesh needs {} + {}",
                scratch.vertex_words, scratch.face_words, layout.vertex_words, layout.face_words
            )));
        }
        let vertex_scratch = BufferRange {
            buffer: scratch.buffer,
            offset: 0,
            size: 4 * layout.vertex_words,
        };
        let face_scratch = BufferRange {
            buffer: scratch.buffer,
            offset: scratch.face_offset,
            size: 4 * layout.face_words,
        };

        // Each binding: a range, the word offset of its data inside the bound range, and the
        // bytes that must be reachable.
        let stream_end =
            |s: &VertexStream, words: u64| s.offset + (vertices - 1) * s.stride + 4 * words;
        let sizes = output_sizes(algorithm, input.vertex_count, input.triangle_count);
        let index_bytes = match input.index_type {
            IndexType::U32 => 12 * faces,
            IndexType::U16 => (6 * faces).div_ceil(4) * 4,
        };
        let bindings: [(Binding, BufferRange, u64, &str); BINDINGS] = [
            (Binding::IndexIn, input.indices, index_bytes, "indices"),
            (
                Binding::PositionIn,
                input.positions.range,
                stream_end(&input.positions, 3),
                "positions",
            ),
            (
                Binding::UvIn,
                input.uvs.range,
                stream_end(&input.uvs, 2),
                "uvs",
            ),
            (
                Binding::NormalIn,
                input.normals.range,
                stream_end(&input.normals, 3),
                "normals",
            ),
            (
                Binding::VertexScratch,
                vertex_scratch,
                4 * layout.vertex_words,
                "scratch",
            ),
            (
                Binding::FaceScratch,
                face_scratch,
                4 * layout.face_words,
                "scratch",
            ),
            (
                Binding::TangentOut,
                output.tangents,
                sizes.tangents,
                "tangents",
            ),
            (
                Binding::IndexOut,
                output.indices,
                sizes.indices,
                "output indices",
            ),
            (Binding::InfoOut, output.info, sizes.info, "info"),
        ];
        for stream in [&input.positions, &input.uvs, &input.normals] {
            if stream.offset % 4 != 0 || stream.stride % 4 != 0 || stream.stride == 0 {
                return Err(Error::Usage(
                    "vertex stream offsets and strides must be non-zero multiples of 4".into(),
                ));
            }
        }
        let mut params = Params {
            vertices: vertices as u32,
            faces: faces as u32,
            position_stride: (input.positions.stride / 4) as u32,
            uv_stride: (input.uvs.stride / 4) as u32,
            normal_stride: (input.normals.stride / 4) as u32,
            reverse_rows: u32::from(overrides.reverse_adjacency_rows),
            ..Params::default()
        };
        let mut infos: Vec<[vk::DescriptorBufferInfo; PARTS]> = Vec::new();
        let mut window_counts: WindowCounts = USUAL;
        window_counts[BINDINGS] = if input.uvs_v_down { FLAG_UV_V_DOWN } else { 0 }
            | match input.index_type {
                IndexType::U32 => 0,
                IndexType::U16 => FLAG_INDICES_U16,
            };
        let mut windows_needed = 1;
        for (binding, range, needed, name) in bindings {
            if range.offset % 4 != 0 || range.size < needed {
                return Err(Error::Usage(format!(
                    "the {name} range holds {} bytes at offset {}, {needed} needed (offsets multiples of 4)",
                    range.size, range.offset
                )));
            }
            if range.buffer == vk::Buffer::null() {
                return Err(Error::Usage(format!("the {name} buffer is null")));
            }
            // SAFETY: the buffer is a valid buffer of this device (caller's contract).
            let held = unsafe { self.device.get_buffer_memory_requirements(range.buffer) }.size;
            if range
                .offset
                .checked_add(needed)
                .is_none_or(|end| end > held)
            {
                return Err(Error::Usage(format!(
                    "the {name} range ends past its buffer ({needed} bytes at offset {}, the buffer holds at most {held})",
                    range.offset
                )));
            }
            // Bind from the aligned offset below the range; the data starts `lead` bytes in.
            let bind_offset = range.offset / alignment * alignment;
            let lead = range.offset - bind_offset;
            let reach = lead + needed;
            let windows = reach.div_ceil(window_bytes);
            if windows > PARTS as u64 {
                return Err(Error::Unsupported(format!(
                    "the {name} binding needs {windows} windows of maxStorageBufferRange ({window_bytes} bytes), more than {PARTS}"
                )));
            }
            windows_needed = windows_needed.max(windows as u32);
            window_counts[binding as usize] = windows as u32;
            let end = bind_offset + reach;
            infos.push(std::array::from_fn(|p| {
                let offset = bind_offset + (p as u64).min(windows - 1) * window_bytes;
                vk::DescriptorBufferInfo::default()
                    .buffer(range.buffer)
                    .offset(offset)
                    .range(window_bytes.min(end - offset))
            }));
            params.window[binding as usize] = (window_bytes / 4) as u32;
            let lead_words = (lead / 4) as u32;
            match binding {
                Binding::IndexIn => params.index_offset = lead_words,
                Binding::PositionIn => {
                    params.position_offset = lead_words + (input.positions.offset / 4) as u32
                }
                Binding::UvIn => params.uv_offset = lead_words + (input.uvs.offset / 4) as u32,
                Binding::NormalIn => {
                    params.normal_offset = lead_words + (input.normals.offset / 4) as u32
                }
                Binding::TangentOut => params.tangent_offset = lead_words,
                Binding::IndexOut => params.index_out_offset = lead_words,
                Binding::InfoOut => params.info_offset = lead_words,
                Binding::VertexScratch | Binding::FaceScratch => {}
            }
        }

        let final_plan = match &output.vertices {
            Some(vertices) => Some(FinalPlan::new(
                input,
                output,
                vertices,
                &vertex_scratch,
                // The most output vertices the algorithm can make.
                sizes.tangents / 16,
                alignment,
                window_bytes,
            )?),
            None => None,
        };
        let pipelines = self.pipelines_for(&window_counts)?;

        let device = &self.device;
        let set = scratch.set;
        if let Some(plan) = &final_plan {
            // SAFETY: the scratch's own sets of the final pass's layout, not in use (the scratch
            // is not pending); the buffers are valid (caller's contract).
            unsafe {
                self.final_pass
                    .write_sets(device, plan, &scratch.final_sets)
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
            let last = match algorithm {
                Algorithm::Lengyel => {
                    timestamp(1);
                    pass(Pass::FaceFrames, faces, 0);
                    timestamp(2);
                    pass(Pass::ResolveOrientation, faces, 0);
                    timestamp(3);
                    pass(Pass::VertexFrames, vertices, 0);
                    timestamp(4);
                    scan(&mut pass, 1);
                    pass(Pass::AssembleVertices, vertices, 0);
                    (Pass::AssembleIndices, 3 * faces)
                }
                Algorithm::Mikktspace => {
                    pass(Pass::WeldInsert, vertices, 0);
                    pass(Pass::WeldResolve, vertices, 0);
                    pass(Pass::CountCorners, 3 * faces, 2);
                    scan(&mut pass, 2);
                    pass(Pass::ScatterCorners, 3 * faces, 2);
                    pass(Pass::SortNormals, vertices, 2);
                    timestamp(1);
                    pass(Pass::MikkFaces, faces, 0);
                    pass(Pass::MikkNeighbors, faces, 0);
                    timestamp(2);
                    pass(Pass::MikkOrientation, faces, 0);
                    timestamp(3);
                    pass(Pass::MikkGroups, vertices, 0);
                    timestamp(4);
                    pass(Pass::MikkAssembleCount, vertices, 0);
                    scan(&mut pass, 1);
                    (Pass::MikkAssemble, vertices)
                }
            };
            // No barrier after the last pass (or the final vertices): the caller's barrier follows
            // (see the contract).
            dispatches += self.dispatch(
                command_buffer,
                pipelines[last.0 as usize],
                last.1,
                max_groups,
                params,
            );
            if let Some(plan) = &final_plan {
                dispatches += self.final_pass.record(
                    device,
                    command_buffer,
                    plan,
                    &scratch.final_sets,
                    max_groups,
                );
            }
            timestamp(5);
        }
        scratch.pending = true;
        Ok(Recorded {
            dispatches,
            windows: windows_needed,
        })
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
