//! What `tbn INPUT OUTPUT` reports: one typed record, written as JSON (`--json`) or as the
//! one-line summary.

use crate::backend::Ran;
use serde::ser::{Serialize, SerializeMap, Serializer};
use tbn::gpu::GpuTimings;
use tbn::Stats;

/// The report of one run.
#[derive(serde::Serialize)]
pub(crate) struct RunReport {
    pub(crate) input: String,
    pub(crate) output: String,
    pub(crate) algorithm: &'static str,
    pub(crate) backend: Ran,
    pub(crate) device: String,
    /// The CPU's vector lanes for the reference ([`tbn::cpu_lanes`]): `avx2` or `baseline`.
    pub(crate) cpu_lanes: &'static str,
    pub(crate) primitives: usize,
    /// Totals over the primitives (`triangles`, `vertices_in`, ... as fields of the report).
    #[serde(flatten, serialize_with = "stats_fields")]
    pub(crate) totals: Stats,
    pub(crate) generated_normals: usize,
    pub(crate) timings_ms: Timings,
    pub(crate) verify: Option<Verification>,
    pub(crate) warnings: Vec<String>,
}

/// Wall-clock milliseconds of each phase, and the GPU's own figures when it ran.
#[derive(serde::Serialize)]
pub(crate) struct Timings {
    pub(crate) load: f64,
    pub(crate) compute: f64,
    pub(crate) verify: f64,
    pub(crate) write: f64,
    #[serde(serialize_with = "gpu_timings")]
    pub(crate) gpu: Option<GpuTimings>,
    pub(crate) total: f64,
}

/// `--verify`'s comparison of the GPU's results with the CPU reference.
#[derive(serde::Serialize)]
pub(crate) struct Verification {
    pub(crate) max_angle_degrees: f64,
    pub(crate) max_length_error: f64,
    pub(crate) w_mismatches: usize,
    pub(crate) primitives_with_different_splits: usize,
    pub(crate) bit_identical_vertices: usize,
    pub(crate) vertices: usize,
    /// Vertices whose tangents differ by more than the software devices' 0.001 degrees.
    pub(crate) vertices_beyond_software_tolerance: usize,
    /// The largest angle allowed on this device.
    pub(crate) tolerance_degrees: f64,
    /// `TBN_SIMULATE_GPU_ULPS`: the GPU's divisions and square roots were moved by up to this
    /// many ULP (0: the device's own arithmetic).
    pub(crate) simulated_gpu_ulps: u32,
}

/// The GPU timings as one object: upload, then each stage by its name, in the order it ran, then
/// download, total, dispatches and windows.
fn gpu_timings<S: Serializer>(
    timings: &Option<GpuTimings>,
    serializer: S,
) -> Result<S::Ok, S::Error> {
    let Some(t) = timings else {
        return serializer.serialize_none();
    };
    let mut map = serializer.serialize_map(None)?;
    map.serialize_entry("upload", &t.upload)?;
    let stages: serde_json::Map<String, serde_json::Value> = t
        .stages
        .iter()
        .map(|s| (s.name.to_string(), s.milliseconds.into()))
        .collect();
    map.serialize_entry("stages", &stages)?;
    map.serialize_entry("download", &t.download)?;
    map.serialize_entry("total", &t.total)?;
    map.serialize_entry("dispatches", &t.dispatches)?;
    map.serialize_entry("windows", &t.windows)?;
    map.end()
}

impl RunReport {
    /// The line `tbn` prints without `--json`.
    pub(crate) fn summary(&self) -> String {
        let t = &self.totals;
        let verified = match &self.verify {
            Some(v) => format!(
                "; verified against the CPU: max angle {:.2e} degrees, {} w mismatches, {}/{} vertices bit-identical",
                v.max_angle_degrees, v.w_mismatches, v.bit_identical_vertices, v.vertices
            ),
            None => String::new(),
        };
        format!(
            "{} -> {}: {} primitive(s), {} triangles, {} -> {} vertices ({} split at mirror seams), \
             {} degenerate faces, {} fallback tangents; {} on {} ({}) in {:.1} ms (total {:.1} ms){verified}",
            self.input,
            self.output,
            self.primitives,
            t.triangles,
            t.vertices_in,
            t.vertices_out,
            t.split_vertices,
            t.degenerate_faces,
            t.fallback_vertices,
            self.algorithm,
            self.backend,
            self.device,
            self.timings_ms.compute,
            self.timings_ms.total,
        )
    }
}

impl Serialize for Ran {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(&self.to_string())
    }
}

/// The counts of [`Stats`] as fields of the report.
fn stats_fields<S: Serializer>(stats: &Stats, serializer: S) -> Result<S::Ok, S::Error> {
    let mut map = serializer.serialize_map(Some(7))?;
    map.serialize_entry("triangles", &stats.triangles)?;
    map.serialize_entry("vertices_in", &stats.vertices_in)?;
    map.serialize_entry("vertices_out", &stats.vertices_out)?;
    map.serialize_entry("split_vertices", &stats.split_vertices)?;
    map.serialize_entry("degenerate_faces", &stats.degenerate_faces)?;
    map.serialize_entry("mirrored_faces", &stats.mirrored_faces)?;
    map.serialize_entry("fallback_vertices", &stats.fallback_vertices)?;
    map.end()
}
