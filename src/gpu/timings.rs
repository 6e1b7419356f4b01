//! Where the GPU's time went: upload, each stage of the algorithm's passes, download.

use crate::Algorithm;

/// Where the time went, in milliseconds. Stage times come from timestamp queries when the queue
/// has them; without them [`GpuTimings::stages`] is empty.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GpuTimings {
    /// Writing the inputs (host copy, plus the staging copy on the device).
    pub upload: f64,
    /// The algorithm's stages in the order they ran ([`stage_names`]).
    pub stages: Vec<StageTime>,
    /// Reading the outputs back.
    pub download: f64,
    /// The whole run on the host clock.
    pub total: f64,
    /// Dispatches recorded (more than one per pass when the dispatch was chunked).
    pub dispatches: u32,
    /// Largest number of windows any binding needed.
    pub windows: u32,
}

/// The time of one stage of an algorithm's passes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageTime {
    /// The stage, one of [`stage_names`] of the algorithm that ran.
    pub name: &'static str,
    /// Milliseconds on the device's clock.
    pub milliseconds: f64,
}

impl GpuTimings {
    /// Adds `other`'s times (of the same algorithm) to these, as for the primitives of one file.
    /// Stages add by name; one measured on only one side keeps that side's time.
    pub fn add(&mut self, other: &GpuTimings) {
        self.upload += other.upload;
        self.download += other.download;
        self.total += other.total;
        self.dispatches += other.dispatches;
        self.windows = self.windows.max(other.windows);
        for stage in &other.stages {
            match self.stages.iter_mut().find(|s| s.name == stage.name) {
                Some(mine) => mine.milliseconds += stage.milliseconds,
                None => self.stages.push(*stage),
            }
        }
    }
}

/// The stages [`GpuTimings`] times for `algorithm`, in the order they run (the shared
/// adjacency first, the assembly last), named after what their passes do: the algorithm's
/// recipe names them where its timestamps are written.
pub fn stage_names(algorithm: Algorithm) -> Vec<&'static str> {
    algorithm.descriptor().gpu.stage_names()
}
