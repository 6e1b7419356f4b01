//! The command line's arguments (clap).

use anyhow::bail;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use tbn::{Algorithm, Error};
use tbn_formats::{Limits, Scene};

#[derive(Parser)]
#[command(
    name = "tbn",
    version,
    about = "Tangent frames for triangle meshes: OBJ or glTF in, glTF with TANGENT out.",
    long_about = "Tangent frames for triangle meshes: OBJ or glTF in, glTF with TANGENT out.\n\n\
                  With no arguments, tbn runs on a generated torus with mirrored UVs and writes tbn-demo.glb.",
    args_conflicts_with_subcommands = true
)]
pub(crate) struct Cli {
    #[command(subcommand)]
    pub(crate) command: Option<Command>,
    #[command(flatten)]
    pub(crate) run: RunArgs,
}

#[derive(Subcommand)]
pub(crate) enum Command {
    /// Print mesh statistics and diagnostics (mikktspace groups and seams) without writing anything.
    Info {
        input: PathBuf,
        /// Machine-readable output on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// List the Vulkan devices tbn can use.
    Devices,
    /// Render the mesh and its tangents to a PNG (needs a Vulkan device; lavapipe works): a
    /// 2 x 2 grid lit with the file's normal map (or a procedural bump pattern, so wrong
    /// tangents show as wrong lighting), tangents as colours, w as colour (mirrored regions
    /// orange), split vertices (yellow) and fallback tangents (magenta). The tangents come from
    /// the CPU reference (which the GPU backend matches), so the markers are exact.
    Preview {
        input: PathBuf,
        /// The PNG to write.
        #[arg(short, long)]
        output: PathBuf,
        /// Image size, WIDTHxHEIGHT (each view is a quarter).
        #[arg(long, default_value = "1024x1024", value_parser = parse_size)]
        size: (u32, u32),
        /// Camera angle around the vertical axis, degrees.
        #[arg(long, default_value_t = 35.0, allow_negative_numbers = true)]
        yaw: f32,
        /// Camera angle above the horizon, degrees.
        #[arg(long, default_value_t = 25.0, allow_negative_numbers = true)]
        pitch: f32,
        /// Tangent algorithm.
        #[arg(long, default_value = "mikktspace", value_parser = algorithm_parser())]
        algorithm: Algorithm,
        /// Vulkan device that renders: an index from `tbn devices` or part of its name.
        #[arg(long)]
        device: Option<String>,
        /// Show morph target N applied (tbn computes its tangents, and the preview blends them
        /// as an engine would), so that the tangents can be seen to follow the deformation.
        #[arg(long, value_name = "N")]
        target: Option<usize>,
        /// The weight of --target (1 is the fully morphed mesh).
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        weight: f32,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// Compare the TANGENTs of two glTF files with the same triangles (tbn's output and a
    /// baker's export, say): share of corners within 0.1, 1 and 5 degrees, the largest angle
    /// and the w agreement. Exit 1 when beyond --max-angle or --min-w-agreement.
    Compare {
        /// The file to check.
        a: PathBuf,
        /// The reference.
        b: PathBuf,
        /// Largest angle (degrees) allowed between corresponding tangents.
        #[arg(long, default_value_t = 1.0)]
        max_angle: f64,
        /// Smallest share of corners (percent) whose w must agree.
        #[arg(long, default_value_t = 100.0)]
        min_w_agreement: f64,
        /// Compare corner by corner without checking that the corners' positions match: for a
        /// quantized or re-encoded copy of the same triangles, whose positions are stored in
        /// another space (KHR_mesh_quantization moves the offset and scale into the node).
        #[arg(long)]
        any_positions: bool,
        /// Machine-readable output on stdout.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        limits: LimitArgs,
    },
    /// Write a generated test mesh (no tangents) to a .glb or .gltf file.
    Generate {
        #[arg(value_enum)]
        kind: MeshKind,
        output: PathBuf,
        /// About how many triangles (at most 100 million).
        #[arg(long, default_value_t = 100_000)]
        triangles: u64,
    },
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum MeshKind {
    /// A torus whose UVs are mirrored halfway round (mirror seams).
    Torus,
    /// A UV sphere with pole fans.
    Sphere,
    /// A flat grid with noise in z, no normals.
    NoisyGrid,
    /// A grid whose right half has mirrored UVs, no normals.
    MirroredGrid,
}

#[derive(clap::Args)]
pub(crate) struct RunArgs {
    /// INPUT OUTPUT: the mesh to read (.obj, .gltf, .glb) and the glTF file to write (.glb or
    /// .gltf, by extension). With --out-dir: any number of meshes and folders of meshes.
    pub(crate) paths: Vec<PathBuf>,
    /// Batch mode: write OUT_DIR/<name>.glb for every input (folders are searched for .obj,
    /// .gltf and .glb files), processing files in parallel on one shared device, and print a
    /// summary. One bad file is reported and the rest go on; the exit code is 2 if any failed.
    #[arg(long)]
    pub(crate) out_dir: Option<PathBuf>,
    /// Tangent algorithm.
    #[arg(long, default_value = "mikktspace", value_parser = algorithm_parser())]
    pub(crate) algorithm: Algorithm,
    /// Where the math runs: auto takes a hardware GPU when there is one and otherwise the CPU
    /// (a software Vulkan driver such as lavapipe is slower than the CPU backend; --device or
    /// --verify makes auto use it), or as named.
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub(crate) backend: Backend,
    /// Vulkan device: an index from `tbn devices` or part of its name.
    #[arg(long)]
    pub(crate) device: Option<String>,
    /// Run both backends and compare: exit 1 if they differ beyond the tolerance
    /// (identical splits and w; tangents within 0.001 degrees on a software device, 0.1 on
    /// hardware).
    #[arg(long)]
    pub(crate) verify: bool,
    /// Print a machine-readable report on stdout.
    #[arg(long)]
    pub(crate) json: bool,
    /// Print nothing but errors and warnings.
    #[arg(short, long)]
    pub(crate) quiet: bool,
    /// Replace the TANGENT a primitive already has. Without it an existing TANGENT is kept (its
    /// normal maps may have been baked against it), and a warning says so.
    #[arg(long)]
    pub(crate) overwrite: bool,
    /// Compute tangents only for primitives whose material has a normal texture (core or
    /// clearcoat), as gltfpack does. Primitives without texture coordinates never get tangents.
    #[arg(long)]
    pub(crate) only_normal_mapped: bool,
    /// The texture coordinates the tangents follow, TEXCOORD_<N>, for every primitive. Without
    /// it each primitive follows its normal texture's texCoord, then the clearcoat normal
    /// texture's, then TEXCOORD_0. A primitive without the set is left without TANGENT.
    #[arg(long, value_name = "N")]
    pub(crate) uv_set: Option<u32>,
    /// How the written TANGENTs are stored. The integer formats are KHR_mesh_quantization's
    /// (added to the file's required extensions): snorm16 is within 0.002 degrees of the
    /// float tangent, snorm8 within 0.4 degrees; w is always exact.
    #[arg(long, value_enum, default_value_t = TangentFormat::Float)]
    pub(crate) tangent_format: TangentFormat,
    /// Write a meshopt-compressed input (EXT_meshopt_compression, KHR_meshopt_compression)
    /// uncompressed. Without it the output is compressed as the input was: the same streams,
    /// modes and filters, TANGENT included.
    #[arg(long)]
    pub(crate) uncompressed: bool,
    #[command(flatten)]
    pub(crate) limits: LimitArgs,
}

impl RunArgs {
    /// Loads `input` and decides which primitives get tangents (`--overwrite`,
    /// `--only-normal-mapped`, `--uv-set`); the primitives left out are named in the scene's
    /// warnings.
    pub(crate) fn load_scene(&self, input: &Path) -> anyhow::Result<Scene> {
        let mut scene = tbn_formats::load(input, &self.limits.limits())?;
        let left_out = scene.apply_tangent_policy(&tbn_formats::TangentPolicy {
            overwrite: self.overwrite,
            only_normal_mapped: self.only_normal_mapped,
            uv_set: self.uv_set,
        })?;
        scene.warnings.extend(left_out);
        if self.uncompressed {
            scene.compression = None;
        }
        Ok(scene)
    }
}

#[derive(clap::Args)]
pub(crate) struct LimitArgs {
    /// Largest input file (and each buffer or MTL file it names), in bytes.
    #[arg(long, default_value_t = Limits::default().max_file_bytes)]
    pub(crate) max_file_bytes: u64,
    /// Largest vertex or index count of one primitive.
    #[arg(long, default_value_t = Limits::default().max_elements)]
    pub(crate) max_elements: usize,
    /// Largest glTF JSON document, in bytes.
    #[arg(long, default_value_t = Limits::default().max_json_bytes)]
    pub(crate) max_json_bytes: u64,
}

impl LimitArgs {
    pub(crate) fn limits(&self) -> Limits {
        Limits {
            max_file_bytes: self.max_file_bytes,
            max_elements: self.max_elements,
            max_json_bytes: self.max_json_bytes,
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum TangentFormat {
    /// 32-bit floats (16 bytes per vertex).
    Float,
    /// Normalized 16-bit integers (8 bytes; adds KHR_mesh_quantization).
    Snorm16,
    /// Normalized 8-bit integers (4 bytes; adds KHR_mesh_quantization).
    Snorm8,
}

impl From<TangentFormat> for tbn::packing::TangentFormat {
    fn from(f: TangentFormat) -> Self {
        match f {
            TangentFormat::Float => tbn::packing::TangentFormat::Float,
            TangentFormat::Snorm16 => tbn::packing::TangentFormat::Snorm16,
            TangentFormat::Snorm8 => tbn::packing::TangentFormat::Snorm8,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Backend {
    /// A hardware GPU if there is one (or the --device named), else the CPU.
    Auto,
    /// Vulkan compute.
    Gpu,
    /// The CPU reference implementation (multi-threaded).
    Cpu,
}

/// `--algorithm`: the library's algorithms by name, each with its summary in `--help`.
fn algorithm_parser() -> impl clap::builder::TypedValueParser<Value = Algorithm> {
    use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
    let names = Algorithm::ALL.map(|a| PossibleValue::new(a.name()).help(a.summary()));
    PossibleValuesParser::new(names)
        .map(|name| Algorithm::from_name(&name).expect("clap accepts only the names it was given"))
}

pub(crate) fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("'{text}' is not WIDTHxHEIGHT"))?;
    let parse = |s: &str| match s.trim().parse::<u32>() {
        Ok(v) if (16..=8192).contains(&v) => Ok(v),
        _ => Err(format!("'{s}' is not a size from 16 to 8192")),
    };
    Ok((parse(w)?, parse(h)?))
}

/// Refuses an output that is not `.glb` or `.gltf`, or that is the input file itself (the
/// files the input names are checked once it is loaded, and again as it is written).
pub(crate) fn check_output_name(input: &Path, output: &Path) -> anyhow::Result<()> {
    let extension = output
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if extension != "glb" && extension != "gltf" {
        bail!(Error::Usage(format!(
            "{}: the output must end in .glb or .gltf",
            output.display()
        )));
    }
    let input_file: Vec<_> = tbn_formats::FileId::of(input).into_iter().collect();
    tbn_formats::check_output(output, &input_file)?;
    Ok(())
}
