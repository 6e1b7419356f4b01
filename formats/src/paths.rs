//! File references inside the input's folder, and the checks before a write.

use crate::error::{Error, Result};
use crate::files::{self, FileId};
use crate::name_for_message;
use std::path::{Component, Path, PathBuf};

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
