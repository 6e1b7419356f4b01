//! Mesh files: the scene model shared by the loaders and the writer, input limits, safe file
//! access inside the input's folder, and the checks before a write.

mod files;
mod gltf;
mod meshopt;
pub use meshopt::Compression;
mod obj;
mod obj_materials;

use serde_json::Value;
use std::io::Write;
use std::path::{Component, Path, PathBuf};
use tbn::error::{Error, Result};
use tbn::mesh::Mesh;
use tbn::tangents::Tangents;
use tbn::view::Strided;

pub(crate) use self::files::read_capped;
pub use self::files::{file_size_limit_as_error, remove_temporary_files_on_signals, FileId};
pub use self::gltf::{
    accessor_vectors, normal_texture, write_gltf, write_gltf_consuming,
    write_gltf_without_tangents, NormalTexture,
};

/// What makes `t` a tangent glTF refuses, if anything: not finite, xyz not of unit length
/// (within the Khronos validator's 0.00674), or w not exactly +1 or -1. The loader replaces such
/// an authored tangent; `tbn compare` counts it as agreeing with nothing.
pub fn tangent_problem(t: &[f32; 4]) -> Option<String> {
    let length = (t[0] as f64).hypot(t[1] as f64).hypot(t[2] as f64);
    if !t.iter().all(|x| x.is_finite()) {
        Some("is not finite".into())
    } else if (length - 1.0).abs() > 0.00674 {
        Some(format!("has length {length:.4}"))
    } else if t[3] != 1.0 && t[3] != -1.0 {
        Some(format!("has w = {}", t[3]))
    } else {
        None
    }
}

/// Caps on what a loader accepts, so a hostile file cannot exhaust memory.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    /// Largest input file (and each external buffer or MTL file) in bytes.
    pub max_file_bytes: u64,
    /// Largest vertex or index count of one primitive.
    pub max_elements: usize,
    /// Largest glTF JSON document (the .gltf file or the GLB JSON chunk).
    pub max_json_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_file_bytes: 4 << 30,
            max_elements: 1 << 28,
            max_json_bytes: 256 << 20,
        }
    }
}

/// One vertex attribute as raw, tightly packed glTF elements, carried through untouched and
/// remapped when vertices are split.
#[derive(Debug, Clone, PartialEq)]
pub struct RawAttribute {
    /// The glTF semantic (`POSITION`, `COLOR_0`, `_CUSTOM`, ...).
    pub semantic: String,
    /// glTF componentType (5126 = float, ...).
    pub component_type: u32,
    /// glTF accessor type (`SCALAR`, `VEC2`, ...).
    pub kind: String,
    /// glTF `normalized` (integers read as [0, 1] or [-1, 1]).
    pub normalized: bool,
    /// Bytes per element.
    pub element_size: usize,
    /// The elements, tightly packed, little-endian.
    pub data: Vec<u8>,
    /// How the file stored it when it was a sparse accessor, so that the output stays sparse.
    pub sparse: Option<Sparse>,
}

/// A sparse accessor's layout: the elements its sparse section sets (their values are in
/// [`RawAttribute::data`]) over a base of zeros or of the base's own elements.
#[derive(Debug, Clone, PartialEq)]
pub struct Sparse {
    /// The elements the sparse section sets, ascending.
    pub indices: Vec<u32>,
    /// The base's elements before the sparse section, tightly packed; `None` for an accessor
    /// with no bufferView (zeros).
    pub base: Option<Vec<u8>>,
}

impl Sparse {
    /// The layout of the elements `source[0], source[1], ...` of an attribute whose elements
    /// are `element_size` bytes: every element copied from a set one is set.
    pub fn gathered(&self, source: &[u32], element_size: usize, count: usize) -> Sparse {
        let mut set = vec![false; count];
        for &i in &self.indices {
            set[i as usize] = true;
        }
        Sparse {
            indices: (0..source.len() as u32)
                .filter(|&v| set[source[v as usize] as usize])
                .collect(),
            base: self.base.as_ref().map(|base| {
                let mut out = Vec::with_capacity(source.len() * element_size);
                for &s in source {
                    let start = s as usize * element_size;
                    out.extend_from_slice(&base[start..start + element_size]);
                }
                out
            }),
        }
    }
}

impl RawAttribute {
    /// A float attribute from `[f32; N]` elements.
    pub fn from_floats<const N: usize>(semantic: &str, elements: &[[f32; N]]) -> Self {
        RawAttribute {
            semantic: semantic.to_string(),
            component_type: 5126,
            kind: match N {
                1 => "SCALAR",
                2 => "VEC2",
                3 => "VEC3",
                _ => "VEC4",
            }
            .to_string(),
            normalized: false,
            element_size: 4 * N,
            data: bytemuck::cast_slice(elements).to_vec(),
            sparse: None,
        }
    }

    /// The attribute of the elements `source[0], source[1], ...` (sparse stays sparse).
    pub fn gathered(&self, source: &[u32]) -> RawAttribute {
        RawAttribute {
            data: self.gather(source, self.element_size),
            sparse: self
                .sparse
                .as_ref()
                .map(|s| s.gathered(source, self.element_size, self.count())),
            ..self.clone()
        }
    }

    /// Number of elements.
    pub fn count(&self) -> usize {
        self.data.len() / self.element_size
    }

    /// The elements `source[0], source[1], ...`, each padded to `stride` bytes.
    pub fn gather(&self, source: &[u32], stride: usize) -> Vec<u8> {
        let mut out = vec![0u8; source.len() * stride];
        self.gather_into(source, stride, &mut out);
        out
    }

    /// [`RawAttribute::gather`] into `out` (`source.len() * stride` zeroed bytes).
    pub fn gather_into(&self, source: &[u32], stride: usize, out: &mut [u8]) {
        for (slot, &s) in out.chunks_exact_mut(stride).zip(source) {
            let start = s as usize * self.element_size;
            slot[..self.element_size].copy_from_slice(&self.data[start..start + self.element_size]);
        }
    }
}

/// One triangle primitive to process.
#[derive(Debug, Clone)]
pub struct ScenePrimitive {
    /// Names the primitive in messages: "mesh 0 'Body' primitive 1" or "object 'Cube'".
    pub label: String,
    /// Position of the primitive in the output's `meshes[mesh_index].primitives`.
    pub mesh_index: usize,
    /// Index of the primitive in its mesh.
    pub primitive_index: usize,
    /// The math input (v-up UVs).
    pub mesh: Mesh,
    /// True when the file had no normals and the loader computed them.
    pub normals_generated: bool,
    /// Every attribute the output carries for this primitive, one element per mesh vertex
    /// (TANGENT excluded: tbn writes its own).
    pub attributes: Vec<RawAttribute>,
    /// Morph targets, each a list of attributes like `attributes`.
    pub targets: Vec<Vec<RawAttribute>>,
    /// The file's own `TANGENT` decoded (a `VEC4`), one per mesh vertex, if it has one; it may
    /// be one glTF refuses ([`ScenePrimitive::tangent_problem`] says why).
    pub tangents: Option<Vec<[f32; 4]>>,
    /// Whether the file stores a `TANGENT` (of any type) for it.
    pub has_tangents: bool,
    /// What makes the file's `TANGENT` one glTF refuses (the wrong type, a zero or non-unit
    /// vector, w not +-1), if it is: such a tangent is replaced, with a warning.
    pub tangent_problem: Option<String>,
    /// The texture coordinates the tangents follow (`TEXCOORD_n`), or `None` when the primitive
    /// has none (its `mesh.uvs` are zeros, and [`Scene::apply_tangent_policy`] leaves it without
    /// tangents).
    pub uv_source: Option<String>,
    /// Whether its material has a normal texture (core or clearcoat).
    pub normal_mapped: bool,
    /// Whether tbn computes and writes its tangents; false for OBJ objects the policy leaves
    /// without them (glTF primitives the policy skips leave [`Scene::primitives`] instead and
    /// are written untouched).
    pub compute: bool,
}

/// Which primitives get tangents ([`Scene::apply_tangent_policy`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TangentPolicy {
    /// Replace a `TANGENT` the file already has (by default it is kept: its normal maps may have
    /// been baked against it).
    pub overwrite: bool,
    /// Only primitives whose material has a normal texture.
    pub only_normal_mapped: bool,
    /// The texture coordinates the tangents follow (`TEXCOORD_n`) for every primitive, instead
    /// of the normal texture's; a primitive without that set is left without tangents.
    pub uv_set: Option<u32>,
}

/// A primitive whose geometry is that of an earlier one (the same accessors), written with the
/// earlier one's results instead of being computed again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PrimitiveCopy {
    /// Its mesh in the output's `meshes`.
    pub mesh_index: usize,
    /// Its index in that mesh.
    pub primitive_index: usize,
    /// The primitive of [`Scene::primitives`] it shares.
    pub of: usize,
}

/// A loaded file: the glTF JSON to write back (built fresh for OBJ), its binary buffers, and
/// the triangle primitives to process.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The file it was read from.
    pub path: PathBuf,
    /// The glTF document to write back, complete (built fresh for OBJ).
    pub json: Value,
    /// The document's binary buffers, in order.
    pub buffers: Vec<Vec<u8>>,
    /// The triangle primitives to process.
    pub primitives: Vec<ScenePrimitive>,
    /// Primitives that read the same accessors as one in `primitives`: written with its results.
    pub copies: Vec<PrimitiveCopy>,
    /// Things worth telling the user that are not errors.
    pub warnings: Vec<String>,
    /// Every file the scene was read from (the input, its buffers, images and MTL files), which
    /// no output may replace.
    pub reads: Vec<FileId>,
    /// How the input was meshopt-compressed, if it was: the output is written compressed the
    /// same way. `None` writes it uncompressed.
    pub compression: Option<Compression>,
}

impl Scene {
    /// The tangents of each morph target of `primitive` on the split of `base` (its computed
    /// tangents; see [`tbn::morph`]), each morphed mesh computed by `compute` (the backend
    /// that computed `base`, so that both backends give the same bits): one entry per target,
    /// `None` for a target that moves no position or normal. Also one line per target whose
    /// folds the base's split or handedness overrides.
    pub fn target_tangents(
        &self,
        primitive: &ScenePrimitive,
        base: &Tangents,
        mut compute: impl FnMut(&Mesh, &str) -> Result<Tangents>,
    ) -> Result<(tbn::morph::MorphTangents, Vec<String>)> {
        let mut targets = Vec::with_capacity(primitive.targets.len());
        let mut lines = Vec::new();
        for k in 0..primitive.targets.len() {
            let label = format!("{} morph target {k}", primitive.label);
            let (positions, normals) = self.target_displacements(primitive, k)?;
            if positions.is_none() && normals.is_none() {
                targets.push(None);
                continue;
            }
            let zeros = vec![[0.0; 3]; primitive.mesh.vertex_count()];
            let mesh = tbn::morph::morphed_mesh(
                &primitive.mesh,
                positions.as_deref().unwrap_or(&zeros),
                normals.as_deref(),
                primitive.normals_generated,
            );
            let morphed = compute(&mesh, &label)?;
            let result = tbn::morph::displacements(base, &morphed);
            if result.split_disagreements + result.handedness_changes > 0 {
                lines.push(format!(
                    "{label}: folds the mesh: {} vertices keep the base's split and {} its w \
                     (glTF cannot displace either)",
                    result.split_disagreements, result.handedness_changes
                ));
            }
            targets.push(Some(result.displacements));
        }
        Ok((targets, lines))
    }

    /// The POSITION and NORMAL displacements of morph target `k` of `primitive` as float
    /// vectors (quantized types decoded), each `None` when the target lacks it.
    #[allow(clippy::type_complexity)]
    pub fn target_displacements(
        &self,
        primitive: &ScenePrimitive,
        k: usize,
    ) -> Result<(Option<Vec<[f32; 3]>>, Option<Vec<[f32; 3]>>)> {
        let quantized = gltf::uses_quantization(&self.json);
        let target = &primitive.targets[k];
        let vectors = |semantic: &str| -> Result<Option<Vec<[f32; 3]>>> {
            let what = format!("{} morph target {k} {semantic}", primitive.label);
            target
                .iter()
                .find(|a| a.semantic == semantic)
                .map(|a| gltf::to_vectors::<3>(a, &what, &self.path, quantized))
                .transpose()
        };
        Ok((vectors("POSITION")?, vectors("NORMAL")?))
    }

    /// Decides, per primitive, whether tbn computes its tangents: not when the file has a
    /// `TANGENT` for it (unless `policy.overwrite`), not when it has no texture coordinates,
    /// and not without a normal texture when `policy.only_normal_mapped`. A glTF primitive
    /// left out is written as it is (with the primitives that share its accessors); an OBJ
    /// object is written without `TANGENT`. Returns one line per primitive left out, saying
    /// why; an error when the chosen UV set cannot be read as texture coordinates.
    pub fn apply_tangent_policy(&mut self, policy: &TangentPolicy) -> Result<Vec<String>> {
        let mut lines = Vec::new();
        let mut kept = Vec::new();
        let mut renumbered = Vec::new();
        // Why each primitive (by its index before this) was left out, for its copies' lines.
        let mut left_out: Vec<Option<String>> = Vec::new();
        let quantized = gltf::uses_quantization(&self.json);
        for mut primitive in std::mem::take(&mut self.primitives) {
            if let Some(set) = policy.uv_set {
                let name = format!("TEXCOORD_{set}");
                if primitive.uv_source.as_deref() != Some(name.as_str()) {
                    let attribute = primitive.attributes.iter().find(|a| a.semantic == name);
                    primitive.uv_source = match attribute {
                        Some(attribute) => {
                            let what = format!("{} {name}", primitive.label);
                            primitive.mesh.uvs =
                                gltf::texture_coordinates(attribute, &what, &self.path, quantized)?;
                            Some(name)
                        }
                        None => None,
                    };
                }
            }
            // A primitive of the input's document can stay as it is; one tbn builds (OBJ) is
            // written without tangents instead.
            let in_document = self.json["meshes"][primitive.mesh_index]["primitives"]
                [primitive.primitive_index]["attributes"]
                .as_object()
                .is_some_and(|attributes| !attributes.is_empty());
            let valid_tangents = primitive.has_tangents && primitive.tangent_problem.is_none();
            if let Some(problem) = &primitive.tangent_problem {
                lines.push(format!(
                    "{}: its TANGENT is invalid ({problem}): {}",
                    primitive.label,
                    if primitive.uv_source.is_some() {
                        "replaced"
                    } else {
                        "kept, with no texture coordinates to compute one from"
                    }
                ));
            }
            let reason = if valid_tangents && !policy.overwrite {
                Some("kept its TANGENT (--overwrite replaces it)".to_string())
            } else if primitive.uv_source.is_none() {
                Some(match policy.uv_set {
                    Some(set) => format!("no TEXCOORD_{set}: left without TANGENT"),
                    None => "no texture coordinates: left without TANGENT".to_string(),
                })
            } else if policy.only_normal_mapped && !primitive.normal_mapped {
                Some("no normal texture: left without TANGENT".to_string())
            } else {
                None
            };
            if let Some(reason) = &reason {
                lines.push(format!("{}: {reason}", primitive.label));
            }
            if reason.is_some() && in_document {
                renumbered.push(None);
                left_out.push(reason);
                continue;
            }
            left_out.push(None);
            primitive.compute = reason.is_none();
            renumbered.push(Some(kept.len()));
            kept.push(primitive);
        }
        self.primitives = kept;
        // A copy shares its primitive's fate; each one left out is named too.
        let path = self.path.display().to_string();
        self.copies.retain_mut(|copy| match renumbered[copy.of] {
            Some(of) => {
                copy.of = of;
                true
            }
            None => {
                if let Some(reason) = &left_out[copy.of] {
                    lines.push(format!(
                        "{path}: mesh {} primitive {}: {reason}",
                        copy.mesh_index, copy.primitive_index
                    ));
                }
                false
            }
        });
        Ok(lines)
    }
}

/// The normals the output's `NORMAL` holds: the file's own, with every zero or non-finite one
/// (which the math replaced, [`tbn::normals::unit_normal`]) written as its replacement.
/// Changes only the written float `NORMAL` attribute, not the mesh the math reads, so the
/// tangents keep their bits. Returns how many normals were replaced.
fn repair_written_normals(primitive: &mut ScenePrimitive) -> usize {
    let Some(normals) = &primitive.mesh.normals else {
        return 0;
    };
    let broken: Vec<usize> = (0..normals.len())
        .filter(|&v| tbn::math::normalized(glam::Vec3::from(normals[v])).is_none())
        .collect();
    let Some(attribute) = primitive
        .attributes
        .iter_mut()
        .find(|a| a.semantic == "NORMAL" && a.component_type == 5126 && a.kind == "VEC3")
    else {
        return 0;
    };
    if broken.is_empty() {
        return 0;
    }
    let mesh = &primitive.mesh;
    let adjacency = tbn::mesh::Adjacency::build(&mesh.indices, mesh.vertex_count());
    for &v in &broken {
        let n = tbn::normals::unit_normal(
            Strided::from_slice(&mesh.positions),
            &mesh.indices,
            Strided::from_slice(normals),
            &adjacency,
            v,
        );
        let bytes: &[u8] = bytemuck::cast_slice(&n);
        attribute.data[12 * v..12 * v + 12].copy_from_slice(bytes);
    }
    broken.len()
}

/// Repairs the written normals of every primitive ([`repair_written_normals`]) and says so.
fn repair_scene_normals(scene: &mut Scene) {
    for primitive in &mut scene.primitives {
        let repaired = repair_written_normals(primitive);
        if repaired > 0 {
            scene.warnings.push(format!(
                "{}: {repaired} zero or unusable normal(s) written as the normal tbn used",
                primitive.label
            ));
        }
    }
}

/// Loads an OBJ, glTF or GLB file (by extension, then by content).
pub fn load(path: &Path, limits: &Limits) -> Result<Scene> {
    let (bytes, id) = read_capped(path, limits.max_file_bytes)?;
    let mut scene = load_contents(path, std::borrow::Cow::Owned(bytes), limits)?;
    scene.reads.push(id);
    Ok(scene)
}

/// Loads a file's contents already in memory; `path` names it in errors, picks the format by
/// extension, and its folder is where referenced files (buffers, MTL) are looked up.
pub fn load_bytes(path: &Path, bytes: &[u8], limits: &Limits) -> Result<Scene> {
    load_contents(path, std::borrow::Cow::Borrowed(bytes), limits)
}

fn load_contents(path: &Path, bytes: std::borrow::Cow<'_, [u8]>, limits: &Limits) -> Result<Scene> {
    // The scene holds the file's data about three times over while it is built (buffers,
    // attributes, the math input).
    tbn::ensure_memory(
        bytes.len().saturating_mul(3),
        &format!("{}: loading", path.display()),
    )?;
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let mut scene = match extension.as_str() {
        "obj" => obj::load(path, &bytes, limits),
        "gltf" | "glb" => gltf::load(path, bytes, limits),
        _ if bytes.starts_with(b"glTF") || bytes.trim_ascii_start().starts_with(b"{") => {
            gltf::load(path, bytes, limits)
        }
        _ => Err(Error::format(
            path,
            "unknown file type (expected .obj, .gltf or .glb)",
        )),
    }?;
    repair_scene_normals(&mut scene);
    Ok(scene)
}

/// A scene around one generated mesh (the demo input).
pub fn scene_from_mesh(name: &str, mesh: Mesh) -> Scene {
    let normals = mesh.normals.clone().unwrap_or_default();
    let mut attributes = vec![RawAttribute::from_floats("POSITION", &mesh.positions)];
    if !normals.is_empty() {
        attributes.push(RawAttribute::from_floats("NORMAL", &normals));
    }
    attributes.push(RawAttribute::from_floats("TEXCOORD_0", &flip_v(&mesh.uvs)));
    Scene {
        path: PathBuf::from(name),
        json: new_gltf_json(&[(name.to_string(), None)], &[]),
        buffers: Vec::new(),
        primitives: vec![ScenePrimitive {
            label: format!("mesh '{name}'"),
            mesh_index: 0,
            primitive_index: 0,
            normals_generated: mesh.normals.is_none(),
            mesh,
            attributes,
            targets: Vec::new(),
            tangents: None,
            has_tangents: false,
            tangent_problem: None,
            uv_source: Some("TEXCOORD_0".into()),
            normal_mapped: false,
            compute: true,
        }],
        copies: Vec::new(),
        warnings: Vec::new(),
        reads: Vec::new(),
        compression: None,
    }
}

/// `(u, 1 - v)`: converts between v-up (OBJ, the library) and v-down (glTF) coordinates.
pub fn flip_v(uvs: &[[f32; 2]]) -> Vec<[f32; 2]> {
    uvs.iter().map(|&[u, v]| [u, 1.0 - v]).collect()
}

/// A minimal glTF document with one node and one mesh (one primitive, attributes left for the
/// writer) per entry of `meshes` (name, material index), and materials by name.
fn new_gltf_json(meshes: &[(String, Option<usize>)], materials: &[Value]) -> Value {
    let nodes: Vec<Value> = meshes
        .iter()
        .enumerate()
        .map(|(i, (name, _))| serde_json::json!({ "mesh": i, "name": name }))
        .collect();
    let mesh_values: Vec<Value> = meshes
        .iter()
        .map(|(name, material)| {
            let mut primitive = serde_json::json!({ "attributes": {}, "mode": 4 });
            if let Some(m) = material {
                primitive["material"] = (*m).into();
            }
            serde_json::json!({ "name": name, "primitives": [primitive] })
        })
        .collect();
    let mut json = serde_json::json!({
        "asset": { "version": "2.0", "generator": concat!("tbn ", env!("CARGO_PKG_VERSION")) },
        "scene": 0,
        "scenes": [ { "nodes": (0..meshes.len()).collect::<Vec<_>>() } ],
        "nodes": nodes,
        "meshes": mesh_values,
    });
    if !materials.is_empty() {
        json["materials"] = Value::Array(materials.to_vec());
    }
    json
}

/// Resolves a file reference from inside a mesh file (buffer uri, image uri, mtllib) to a
/// regular file inside `folder`: no scheme, no absolute path, no `..`, no link leaving the
/// folder. `what` names the reference in errors.
pub(crate) fn resolve_inside(
    folder: &Path,
    reference: &str,
    input: &Path,
    what: &str,
) -> Result<PathBuf> {
    let refuse = |why: &str| {
        Error::format(
            input,
            format!("{what} '{}': {why}", name_for_message(reference)),
        )
    };
    if reference.contains(':') || reference.starts_with('\\') {
        return Err(refuse(
            "only relative paths inside the input's folder are allowed",
        ));
    }
    let relative = Path::new(reference);
    for component in relative.components() {
        match component {
            Component::Normal(_) | Component::CurDir => {}
            _ => {
                return Err(refuse(
                    "only relative paths inside the input's folder are allowed",
                ))
            }
        }
    }
    let joined = folder.join(relative);
    let canonical_folder = folder.canonicalize().map_err(|e| Error::io(folder, e))?;
    let canonical = joined.canonicalize().map_err(|e| Error::io(&joined, e))?;
    if !canonical.starts_with(&canonical_folder) {
        return Err(refuse("it leads outside the input's folder"));
    }
    Ok(canonical)
}

/// The folder a path lives in (`.` for a bare file name).
pub(crate) fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Checks that `output` may be written by a run that reads the files `reads`: it is not one of
/// them (by identity, so links and other spellings count), its name is valid UTF-8 (a `.gltf`
/// names its `.bin` in JSON), and it is a regular file if it exists.
pub fn check_output(output: &Path, reads: &[FileId]) -> Result<()> {
    if output.to_str().is_none() {
        return Err(Error::Usage(format!(
            "{}: output names must be valid UTF-8",
            output.display()
        )));
    }
    match std::fs::metadata(output) {
        Ok(metadata) if reads.contains(&FileId::from(&metadata)) => Err(Error::Usage(format!(
            "{}: refusing to overwrite the input or a file it reads",
            output.display()
        ))),
        Ok(metadata) if !metadata.is_file() => Err(Error::Usage(format!(
            "{}: exists and is not a regular file",
            output.display()
        ))),
        _ => Ok(()),
    }
}

/// Writes `bytes` to `output` whole or not at all (an unnamed file linked into place once
/// synced), after [`check_output`].
pub fn write_file(output: &Path, bytes: &[u8], reads: &[FileId]) -> Result<()> {
    check_output(output, reads)?;
    files::write_files(&[files::Target {
        path: output.to_path_buf(),
        placement: files::Placement::Replace,
        pieces: &[bytes],
    }])
}

/// `text` as it may reach a terminal: control characters (escape sequences included) written as
/// `\u{1b}` and the like, and at most `max_chars` characters kept, the rest shown as `...`.
/// Names and uris from a file go through this before they are put in a message.
pub fn printable(text: &str, max_chars: usize) -> String {
    let mut out = String::with_capacity(text.len().min(max_chars + 8));
    for (count, c) in text.chars().enumerate() {
        if count == max_chars {
            out.push_str("...");
            break;
        }
        if c.is_control() {
            out.extend(c.escape_unicode());
        } else {
            out.push(c);
        }
    }
    out
}

/// A name from a file (mesh, object, material, uri) for a message: [`printable`], 80 characters.
pub(crate) fn name_for_message(name: &str) -> String {
    printable(name, 80)
}

thread_local! {
    static INSIDE_GUARD: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs third-party parsing code that may panic on malformed input, turning a panic into
/// `Err(message)`. While it runs, the hook from [`install_panic_hook`] stays silent.
pub(crate) fn guarded<T>(f: impl FnOnce() -> T) -> std::result::Result<T, String> {
    let was_inside = INSIDE_GUARD.with(|g| g.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    INSIDE_GUARD.with(|g| g.set(was_inside));
    result.map_err(|payload| {
        payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "parser panicked".to_string())
            .lines()
            .next()
            .unwrap_or_default()
            .to_string()
    })
}

/// Installs a panic hook that keeps quiet about the parser panics tbn turns into errors and
/// prints other panics as one line. For binaries; libraries leave the hook to the application.
pub fn install_panic_hook() {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        if INSIDE_GUARD.with(|g| g.get()) {
            return;
        }
        if std::env::var_os("RUST_BACKTRACE").is_some() {
            previous(info);
        } else {
            let message = info
                .payload()
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| info.payload().downcast_ref::<String>().cloned())
                .unwrap_or_default();
            // A stderr that cannot be written (a full disk) is no reason to abort.
            let _ = writeln!(
                std::io::stderr(),
                "tbn: internal error: {} (please report this)",
                printable(&message, 1000)
            );
        }
    }));
}
