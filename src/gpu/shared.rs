//! The device state the pipelines and every scratch share ([`Shared`]): what the pass files
//! take by reference. It owns the pipeline layouts, the pipeline sets and the final pass, and
//! destroys them when the last holder goes.

use super::final_vertices::FinalPass;
use super::vulkan::WindowCounts;
use crate::Algorithm;
use ash::vk;
use std::collections::HashMap;
use std::sync::atomic::AtomicU64;
use std::sync::Mutex;

/// What the pipelines and every [`Scratch`] made from them share. It is destroyed when the last
/// of them goes, so a scratch that is still pending (and therefore never freed) also keeps the
/// pipelines its commands use.
pub(super) struct Shared {
    pub(super) device: ash::Device,
    pub(super) memory_properties: vk::PhysicalDeviceMemoryProperties,
    pub(super) limits: vk::PhysicalDeviceLimits,
    pub(super) set_layout: vk::DescriptorSetLayout,
    pub(super) pipeline_layout: vk::PipelineLayout,
    /// The algorithms the pipelines were built for.
    pub(super) algorithms: Vec<Algorithm>,
    /// `PipelineOptions::simulated_gpu_ulps`: specialisation constant 10 of every pass.
    pub(super) simulated_gpu_ulps: u32,
    /// One pipeline per pass (null for passes of other algorithms), specialised for bindings of
    /// one window each: every mesh whose buffers fit `maxStorageBufferRange`.
    pub(super) pipelines: Vec<vk::Pipeline>,
    /// The same for other window counts per binding, each set built the first time a mesh needs
    /// it (the window arithmetic on every word costs lavapipe most of its time, so each binding
    /// is compiled with only the windows it has).
    pub(super) windowed_pipelines: Mutex<HashMap<WindowCounts, Vec<vk::Pipeline>>>,
    /// Device memory allocations and descriptor pools tbn holds now, on this device.
    pub(super) live_objects: AtomicU64,
    /// The optional pass that writes the engine's final vertices.
    pub(super) final_pass: FinalPass,
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: these objects were created by `TangentPipelines::new` (or `pipelines_for`)
        // on this device. `Shared` goes only when the pipelines and every scratch are gone; a
        // scratch dropped while pending leaks its reference, so no pending command uses them.
        unsafe {
            let windowed = self
                .windowed_pipelines
                .get_mut()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            for &pipeline in self.pipelines.iter().chain(windowed.values().flatten()) {
                self.device.destroy_pipeline(pipeline, None);
            }
            self.device
                .destroy_pipeline_layout(self.pipeline_layout, None);
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
        self.final_pass.destroy(&self.device);
    }
}

/// What one [`TangentPipelines::record`](super::TangentPipelines::record) recorded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recorded {
    /// Dispatches recorded (more than one per pass when a pass exceeds
    /// `maxComputeWorkGroupCount`).
    pub dispatches: u32,
    /// The largest number of `maxStorageBufferRange` windows a binding needed.
    pub windows: u32,
}
