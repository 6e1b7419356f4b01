//! The optional last pass (`shaders/final_vertices.comp`): the engine's final vertex buffer and
//! indirect draw written on the GPU, so an engine draws the processed mesh with no read-back.
//! Every output vertex copies the engine's streams from its source vertex (the split copies
//! included), takes its tangent, and, where tbn replaced a zero or non-finite input normal,
//! that replacement; a `VkDrawIndexedIndirectCommand` draws the new index buffer.
//!
//! Every binding is up to three `maxStorageBufferRange` windows, laid out by the passes' own
//! `bindings::windows`. The layout arithmetic (`FinalPlan::new`) is safe code; only `FinalPass`'s Vulkan calls
//! are `unsafe`.

use super::bindings::{windows, WindowLimits};
use super::buffers::MAX_VERTEX_COPIES;
use super::buffers::{BufferRange, FinalVertices, MeshInput, MeshOutput};
use super::vulkan::{compute_layouts, compute_pipeline, dispatch_in_chunks, PARTS};
use crate::error::{Error, Result};
use crate::packing::TangentFormat;
use ash::vk;

/// Descriptor sets of the pass one scratch holds: one per copy, tangents, normals.
pub(super) const FINAL_SETS: usize = MAX_VERTEX_COPIES + 2;
/// Bindings of the pass's set; `shaders/final_vertices.comp` declares them.
pub(super) const FINAL_BINDINGS: usize = 7;
/// Bytes of a `VkDrawIndexedIndirectCommand`.
pub(super) const DRAW_INDEXED_INDIRECT_BYTES: u64 = 20;

/// Push constants; `FinalParams` in the shader. Offsets and strides in words.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct FinalParams {
    pub(super) base: u32,
    pub(super) count: u32,
    vertices: u32,
    faces: u32,
    mode: u32,
    words: u32,
    source_offset: u32,
    source_stride: u32,
    destination_offset: u32,
    destination_stride: u32,
    draw_offset: u32,
    info_offset: u32,
    tangents_offset: u32,
    input_normal_offset: u32,
    input_normal_stride: u32,
    tangent_format: u32,
    /// Words per descriptor window: every binding is [`PARTS`] windows of this many words.
    window: u32,
}

const NONE: u32 = u32::MAX;

/// What one final dispatch writes (`FinalParams::mode`; `FINAL_*` in the generated contract).
pub(super) mod mode {
    /// Copy the engine's stream words of each vertex.
    pub(crate) const COPY: u32 = 0;
    /// Write each output vertex's tangent (and the draw).
    pub(crate) const TANGENTS: u32 = 1;
    /// Write the normals tbn replaced.
    pub(crate) const NORMALS: u32 = 2;
}

/// `FinalParams::tangent_format`: the shader's number for each format (`TANGENT_FORMAT_*` in
/// the generated contract).
pub(super) fn format_code(format: TangentFormat) -> u32 {
    match format {
        TangentFormat::Float => 0,
        TangentFormat::Snorm16 => 1,
        TangentFormat::Snorm8 => 2,
        TangentFormat::Octahedral16 => 3,
        TangentFormat::QTangent16 => 4,
    }
}
/// Bindings, in the shader's order.
const INFO: usize = 0;
const TANGENTS: usize = 1;
const SCRATCH: usize = 2;
const INPUT_NORMALS: usize = 3;
const SOURCE: usize = 4;
const DESTINATION: usize = 5;
const DRAW: usize = 6;

/// One binding: the buffer, its [`PARTS`] windows (the descriptors' offsets and ranges, past
/// the data's reach repeating the last) and the words before the data in the first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Bound {
    pub(super) buffer: vk::Buffer,
    pub(super) windows: [(u64, u64); PARTS],
    lead_words: u32,
}

/// Binds `needed` bytes at `offset` of `range` (past its start) as up to [`PARTS`] windows of
/// `limits.window_bytes`, as the other passes bind theirs.
fn bind(
    range: &BufferRange,
    offset: u64,
    needed: u64,
    limits: WindowLimits,
    name: &str,
) -> Result<Bound> {
    let start = range.offset + offset;
    if start % 4 != 0 || offset + needed > range.size {
        return Err(Error::InvalidArgument(format!(
            "the final {name} range holds {} bytes at offset {}, {} needed (multiples of 4)",
            range.size,
            range.offset,
            offset + needed
        )));
    }
    let data = BufferRange {
        buffer: range.buffer,
        offset: start,
        size: needed,
    };
    // tbn cannot know the size of a VkBuffer it did not make: the caller's range says it.
    let windows = windows(
        &data,
        needed.max(4),
        u64::MAX,
        limits,
        &format!("final {name}"),
    )?;
    Ok(Bound {
        buffer: range.buffer,
        windows: windows.descriptors,
        lead_words: windows.lead_words,
    })
}

/// One dispatch of the pass: its bindings and push constants.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct FinalDispatch {
    pub(super) bindings: [Bound; FINAL_BINDINGS],
    pub(super) params: FinalParams,
}

/// The dispatches a mesh's final pass records, checked and laid out before anything is
/// recorded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) struct FinalPlan {
    /// Copies first, then tangents (and the draw), then normals.
    pub(super) dispatches: Vec<FinalDispatch>,
    /// Output vertices each dispatch covers (the most there can be).
    pub(super) items: u64,
    /// How many of the dispatches are copies.
    pub(super) copies: usize,
}

impl FinalPlan {
    /// Lays out `vertices` for a mesh of `input` whose passes write `output` and whose unit
    /// normals are in `scratch` (the vertex scratch region), with room for `most` output
    /// vertices, each binding in windows as `limits` allows.
    pub(super) fn new(
        input: &MeshInput,
        output: &MeshOutput,
        vertices: &FinalVertices,
        scratch: &BufferRange,
        most: u64,
        limits: WindowLimits,
    ) -> Result<FinalPlan> {
        let v = input.vertex_count as u64;
        let bind = |range: &BufferRange, offset: u64, needed: u64, name: &str| {
            bind(range, offset, needed, limits, name)
        };
        let info = bind(&output.info, 0, output.info.size, "info")?;
        let tangents = bind(&output.tangents, 0, 16 * most, "tangents")?;
        let unit_normals = bind(scratch, 0, 12 * v, "scratch")?;
        let normals_in = &input.normals;
        let input_normals = bind(
            &normals_in.range,
            normals_in.offset,
            (v - 1) * normals_in.stride + 12,
            "input normals",
        )?;
        let draw = match &vertices.draw {
            Some(range) => Some(bind(range, 0, DRAW_INDEXED_INDIRECT_BYTES, "draw")?),
            None => None,
        };
        let stride = |bytes: u64, name: &str| -> Result<u32> {
            if bytes % 4 != 0 || bytes == 0 {
                return Err(Error::InvalidArgument(format!(
                    "the final {name} stride {bytes} is not a non-zero multiple of 4"
                )));
            }
            u32::try_from(bytes / 4).map_err(|_| {
                Error::InvalidArgument(format!("the final {name} stride {bytes} is too large"))
            })
        };
        let base = FinalParams {
            vertices: input.vertex_count,
            faces: input.triangle_count,
            info_offset: info.lead_words,
            tangents_offset: tangents.lead_words,
            input_normal_offset: input_normals.lead_words,
            input_normal_stride: stride(normals_in.stride, "input normal")?,
            tangent_format: format_code(vertices.tangent_format),
            draw_offset: NONE,
            window: (limits.window_bytes / 4) as u32,
            ..FinalParams::default()
        };
        let bindings = |source: Bound, destination: Bound| {
            let mut all = [info; FINAL_BINDINGS];
            all[INFO] = info;
            all[TANGENTS] = tangents;
            all[SCRATCH] = unit_normals;
            all[INPUT_NORMALS] = input_normals;
            all[SOURCE] = source;
            all[DESTINATION] = destination;
            all[DRAW] = draw.unwrap_or(info);
            all
        };
        let mut dispatches = Vec::new();
        for copy in vertices.copies.iter().flatten() {
            let words = copy.words as u64;
            if words == 0 || 4 * words > copy.source_stride || 4 * words > copy.destination_stride {
                return Err(Error::InvalidArgument(format!(
                    "a final copy of {words} words does not fit its strides ({} and {} bytes)",
                    copy.source_stride, copy.destination_stride
                )));
            }
            let source = bind(
                &copy.source,
                0,
                (v - 1) * copy.source_stride + 4 * words,
                "source",
            )?;
            let destination = bind(
                &copy.destination,
                0,
                (most - 1) * copy.destination_stride + 4 * words,
                "destination",
            )?;
            dispatches.push(FinalDispatch {
                bindings: bindings(source, destination),
                params: FinalParams {
                    mode: mode::COPY,
                    words: copy.words,
                    source_offset: source.lead_words,
                    source_stride: stride(copy.source_stride, "source")?,
                    destination_offset: destination.lead_words,
                    destination_stride: stride(copy.destination_stride, "destination")?,
                    ..base
                },
            });
        }
        let copies = dispatches.len();
        let streams = [
            (
                vertices.tangents,
                mode::TANGENTS,
                4 * vertices.tangent_format.words() as u64,
                "tangent",
            ),
            (vertices.normals, mode::NORMALS, 12, "normal"),
        ];
        for (stream, mode, bytes, name) in streams {
            let Some(stream) = stream else {
                if mode == mode::TANGENTS && draw.is_some() {
                    // The draw alone: the tangent mode with no vertex written (no room).
                    dispatches.push(FinalDispatch {
                        bindings: bindings(info, info),
                        params: FinalParams {
                            mode: mode::TANGENTS,
                            vertices: 0,
                            draw_offset: draw.map_or(NONE, |d| d.lead_words),
                            ..base
                        },
                    });
                }
                continue;
            };
            let destination = bind(
                &stream.range,
                stream.offset,
                (most - 1) * stream.stride + bytes,
                name,
            )?;
            dispatches.push(FinalDispatch {
                bindings: bindings(info, destination),
                params: FinalParams {
                    mode,
                    destination_offset: destination.lead_words,
                    destination_stride: stride(stream.stride, name)?,
                    draw_offset: match draw {
                        Some(d) if mode == mode::TANGENTS => d.lead_words,
                        _ => NONE,
                    },
                    ..base
                },
            });
        }
        Ok(FinalPlan {
            dispatches,
            items: most,
            copies,
        })
    }
}

/// The pass's descriptor set layout, pipeline layout and pipeline, made with the others.
pub(super) struct FinalPass {
    pub(super) set_layout: vk::DescriptorSetLayout,
    pub(super) pipeline_layout: vk::PipelineLayout,
    pub(super) pipeline: vk::Pipeline,
}

impl FinalPass {
    /// Builds the pass on `device`, its divisions and square roots moved by up to
    /// `simulated_gpu_ulps` ULP (`PipelineOptions::simulated_gpu_ulps`). On error, what was made
    /// is destroyed.
    pub(super) fn new(
        device: &ash::Device,
        cache: vk::PipelineCache,
        simulated_gpu_ulps: u32,
    ) -> Result<FinalPass> {
        let mut pass = FinalPass {
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            pipeline: vk::Pipeline::null(),
        };
        let built = pass.build(device, cache, simulated_gpu_ulps);
        if built.is_err() {
            pass.destroy(device);
        }
        built.map(|()| pass)
    }

    fn build(
        &mut self,
        device: &ash::Device,
        cache: vk::PipelineCache,
        simulated_gpu_ulps: u32,
    ) -> Result<()> {
        (self.set_layout, self.pipeline_layout) = compute_layouts(
            device,
            FINAL_BINDINGS as u32,
            PARTS as u32,
            std::mem::size_of::<FinalParams>() as u32,
        )?;
        // SIMULATED_GPU_ULPS (math.glsl) is specialisation constant 10.
        let entries = [vk::SpecializationMapEntry::default()
            .constant_id(10)
            .offset(0)
            .size(std::mem::size_of::<u32>())];
        let words = [simulated_gpu_ulps];
        let specialization = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(bytemuck::cast_slice(&words));
        // SAFETY: the pass's own SPIR-V on its own layout; the cache, if any, is valid during
        // `new` (its caller's contract).
        self.pipeline = unsafe {
            compute_pipeline(
                device,
                include_bytes!("../../shaders/spv/final_vertices.spv"),
                self.pipeline_layout,
                cache,
                Some(&specialization),
            )
        }?;
        Ok(())
    }

    /// Destroys what was made (null handles are ignored by Vulkan).
    pub(super) fn destroy(&self, device: &ash::Device) {
        // SAFETY: made on this device by `new`; the owner guarantees no pending use.
        unsafe {
            device.destroy_pipeline(self.pipeline, None);
            device.destroy_pipeline_layout(self.pipeline_layout, None);
            device.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }

    /// Points `sets` at the plan's bindings (one set per dispatch).
    ///
    /// # Safety
    /// The sets are this pass's layout, not in use by pending work; the buffers are valid.
    pub(super) unsafe fn write_sets(
        &self,
        device: &ash::Device,
        plan: &FinalPlan,
        sets: &[vk::DescriptorSet],
    ) {
        let infos: Vec<[[vk::DescriptorBufferInfo; PARTS]; FINAL_BINDINGS]> = plan
            .dispatches
            .iter()
            .map(|d| {
                d.bindings.map(|b| {
                    b.windows.map(|(offset, range)| {
                        vk::DescriptorBufferInfo::default()
                            .buffer(b.buffer)
                            .offset(offset)
                            .range(range)
                    })
                })
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = infos
            .iter()
            .zip(sets)
            .flat_map(|(info, &set)| {
                info.iter().enumerate().map(move |(b, buffer)| {
                    vk::WriteDescriptorSet::default()
                        .dst_set(set)
                        .dst_binding(b as u32)
                        .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                        .buffer_info(buffer)
                })
            })
            .collect();
        // SAFETY: guaranteed by the caller.
        unsafe { device.update_descriptor_sets(&writes, &[]) };
    }

    /// Records the plan's dispatches after the passes, in dispatches of at most `max_groups`
    /// workgroups. Returns the dispatches recorded.
    ///
    /// # Safety
    /// `command_buffer` is recording, after the passes that wrote the tangents and info;
    /// `sets` were written by [`FinalPass::write_sets`] for this plan.
    pub(super) unsafe fn record(
        &self,
        device: &ash::Device,
        command_buffer: vk::CommandBuffer,
        plan: &FinalPlan,
        sets: &[vk::DescriptorSet],
        max_groups: u64,
    ) -> u32 {
        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        let barrier = |src: vk::AccessFlags, dst: vk::AccessFlags| {
            [vk::MemoryBarrier::default()
                .src_access_mask(src)
                .dst_access_mask(dst)]
        };
        let mut count = 0;
        // SAFETY: guaranteed by the caller; every barrier states its hazard.
        unsafe {
            // Barrier: the passes' writes to the tangents, info and scratch must be visible to
            // this pass's reads.
            device.cmd_pipeline_barrier(
                command_buffer,
                compute,
                compute,
                vk::DependencyFlags::empty(),
                &barrier(vk::AccessFlags::SHADER_WRITE, vk::AccessFlags::SHADER_READ),
                &[],
                &[],
            );
            device.cmd_bind_pipeline(
                command_buffer,
                vk::PipelineBindPoint::COMPUTE,
                self.pipeline,
            );
            for (k, (dispatch, &set)) in plan.dispatches.iter().zip(sets).enumerate() {
                if k > 0 {
                    // Barrier: the tangents and normals land over what the copies wrote, and
                    // streams may share a buffer: each dispatch's writes come after the last's
                    // (write after write, as the bound ranges may overlap).
                    device.cmd_pipeline_barrier(
                        command_buffer,
                        compute,
                        compute,
                        vk::DependencyFlags::empty(),
                        &barrier(vk::AccessFlags::SHADER_WRITE, vk::AccessFlags::SHADER_WRITE),
                        &[],
                        &[],
                    );
                }
                device.cmd_bind_descriptor_sets(
                    command_buffer,
                    vk::PipelineBindPoint::COMPUTE,
                    self.pipeline_layout,
                    0,
                    &[set],
                    &[],
                );
                let items = if dispatch.params.vertices == 0 {
                    1
                } else {
                    plan.items
                };
                count += dispatch_in_chunks(
                    device,
                    command_buffer,
                    self.pipeline_layout,
                    items,
                    max_groups,
                    |base, count| FinalParams {
                        base,
                        count,
                        ..dispatch.params
                    },
                );
            }
        }
        count
    }
}

#[cfg(test)]
mod tests;
