//! The pipeline sets of the device state: one pipeline per pass of the algorithms built for,
//! specialised per window count, built the first time a mesh needs a set.

use super::passes::PASSES;
use super::shared::Shared;
use super::vulkan::{compute_pipeline, WindowCounts, USUAL};
use crate::error::{Error, Result};
use ash::vk;

impl Shared {
    /// One pipeline per pass of `self.algorithms` (null for the others), specialised for
    /// `windows`. On error, the pipelines built so far are destroyed.
    pub(super) fn build_pipelines(
        &self,
        windows: &WindowCounts,
        cache: vk::PipelineCache,
    ) -> Result<Vec<vk::Pipeline>> {
        let mut pipelines = Vec::new();
        let built = self.build_pipelines_into(windows, cache, &mut pipelines);
        if built.is_err() {
            for pipeline in pipelines.drain(..) {
                // SAFETY: built just now on this device and never recorded.
                unsafe { self.device.destroy_pipeline(pipeline, None) };
            }
        }
        built.map(|()| pipelines)
    }

    /// [`Shared::build_pipelines`]' work: pushes each pipeline as it is built.
    pub(super) fn build_pipelines_into(
        &self,
        windows: &WindowCounts,
        cache: vk::PipelineCache,
        pipelines: &mut Vec<vk::Pipeline>,
    ) -> Result<()> {
        let device = &self.device;
        let word = std::mem::size_of::<u32>();
        // Constants 0..=BINDINGS: the window counts and input flags; the next one:
        // SIMULATED_GPU_ULPS (math.glsl).
        let mut words = windows.to_vec();
        words.push(self.simulated_gpu_ulps);
        let entries: Vec<vk::SpecializationMapEntry> = (0..words.len())
            .map(|b| {
                vk::SpecializationMapEntry::default()
                    .constant_id(b as u32)
                    .offset((b * word) as u32)
                    .size(word)
            })
            .collect();
        let data: &[u8] = bytemuck::cast_slice(&words);
        let specialization = vk::SpecializationInfo::default()
            .map_entries(&entries)
            .data(data);
        for (pass, spv) in PASSES {
            if !self
                .algorithms
                .iter()
                .any(|a| a.descriptor().gpu.uses(pass))
            {
                pipelines.push(vk::Pipeline::null());
                continue;
            }
            // SAFETY: the pass's own SPIR-V on the layout of common.glsl's bindings; the
            // cache, if any, is the caller's and valid during `new` (its contract).
            pipelines.push(unsafe {
                compute_pipeline(
                    device,
                    spv,
                    self.pipeline_layout,
                    cache,
                    Some(&specialization),
                )
            }?);
        }
        Ok(())
    }

    /// The pipelines for bindings of `windows` windows and the input flags: the usual set, or
    /// another, built now if no mesh has needed it yet.
    pub(super) fn pipelines_for(&self, windows: &WindowCounts) -> Result<Vec<vk::Pipeline>> {
        if *windows == USUAL {
            return Ok(self.pipelines.clone());
        }
        let mut sets = self
            .windowed_pipelines
            .lock()
            .map_err(|_| Error::Gpu("a thread panicked building pipelines".into()))?;
        if let Some(set) = sets.get(windows) {
            return Ok(set.clone());
        }
        let set = self.build_pipelines(windows, vk::PipelineCache::null())?;
        sets.insert(*windows, set.clone());
        Ok(set)
    }

    pub(super) fn set_layout(&self) -> vk::DescriptorSetLayout {
        self.set_layout
    }
}
