//! Files on disk: identities (device and inode) to tell whether two paths name one file, reads
//! that open first and check the open handle, and writes that put each target in place whole or
//! not at all, leaving no temporary file behind when the process is killed.
//!
//! On Linux a new file is written unnamed (`O_TMPFILE`), synced, and only then linked into the
//! folder, so a kill (even `SIGKILL`) while it is written leaves nothing. Replacing an existing
//! file links the unnamed file under a temporary name and renames it over the target at once;
//! that name, and the named temporary files of filesystems without `O_TMPFILE`, are removed by
//! [`remove_temporary_files_on_signals`] when SIGINT, SIGTERM or SIGHUP arrives. No handler runs
//! on `SIGKILL`: one that lands between that link and the rename leaves the temporary name, and
//! the next write into that folder removes the names whose process has ended.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::Write;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::Mutex;

/// A file's identity: the same for every path, link or spelling that leads to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FileId {
    device: u64,
    inode: u64,
}

impl FileId {
    /// The identity of the file `path` leads to (links followed), if it exists.
    pub fn of(path: &Path) -> Option<FileId> {
        std::fs::metadata(path).ok().map(|m| FileId::from(&m))
    }
}

impl From<&std::fs::Metadata> for FileId {
    fn from(metadata: &std::fs::Metadata) -> Self {
        FileId {
            device: metadata.dev(),
            inode: metadata.ino(),
        }
    }
}

/// Opens `path` for reading without blocking (a FIFO or device answers at once instead of
/// waiting for a writer) and checks, on the open handle, that it is a regular file no larger
/// than `cap` bytes. The check is on what was opened, so a file swapped between a check and the
/// open cannot slip through.
pub(crate) fn open_regular(path: &Path, cap: u64) -> Result<(File, u64, FileId)> {
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(
            rustix::fs::OFlags::NONBLOCK.bits() as i32 | rustix::fs::OFlags::NOCTTY.bits() as i32,
        )
        .open(path)
        .map_err(|e| Error::io(path, e))?;
    let metadata = file.metadata().map_err(|e| Error::io(path, e))?;
    if !metadata.is_file() {
        return Err(Error::format(path, "not a regular file"));
    }
    if metadata.len() > cap {
        return Err(Error::format(
            path,
            format!(
                "file is {} bytes, over the limit of {cap} (raise it with --max-file-bytes)",
                metadata.len()
            ),
        ));
    }
    Ok((file, metadata.len(), FileId::from(&metadata)))
}

/// Reads a whole regular file (see [`open_regular`]), with its identity.
pub(crate) fn read_capped(path: &Path, cap: u64) -> Result<(Vec<u8>, FileId)> {
    let (mut file, length, id) = open_regular(path, cap)?;
    let mut bytes = Vec::new();
    bytes.try_reserve_exact(length as usize).map_err(|_| {
        Error::OutOfMemory(format!(
            "{}: reading the file needs {} MiB, which the system refused",
            path.display(),
            length.div_ceil(1 << 20)
        ))
    })?;
    // The length check was on the handle; a file that grows while read stops at the cap.
    std::io::Read::read_to_end(&mut std::io::Read::take(&mut file, cap), &mut bytes)
        .map_err(|e| Error::io(path, e))?;
    Ok((bytes, id))
}

/// How a target of [`write_files`] may be put in place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Placement {
    /// The target must not exist yet (a fresh `.bin` name that only the new `.gltf` names).
    New,
    /// The target is replaced if it exists (its permissions are kept).
    Replace,
}

/// One file to write: where, how, and its bytes as consecutive pieces.
pub(crate) struct Target<'a> {
    pub path: PathBuf,
    pub placement: Placement,
    pub pieces: &'a [&'a [u8]],
}

/// The most bytes handed to one `write`. In a virtual machine with free-page reporting (free
/// blocks go back to the host), one 36 MB `write` into the page cache took 129-171 ms in pieces
/// of 4 MiB or more and 13-17 ms in pieces of 256 KiB to 1 MiB (`docs/performance.md`): Linux
/// sizes a file's page-cache folios by the write, and the large ones come from the blocks the
/// host took back. 36 calls instead of one cost nothing measurable elsewhere.
const WRITE_CHUNK_BYTES: usize = 1 << 20;

/// Writes every target in order so that each holds its old content or the complete new one:
/// all are written and synced first, then put in place one after the other (so the last target
/// appears last: a `.gltf` after the `.bin` it names), then the folders are synced. If putting
/// one in place fails, the targets already placed as [`Placement::New`] are removed again.
pub(crate) fn write_files(targets: &[Target<'_>]) -> Result<()> {
    for target in targets {
        remove_names_left_by_ended_runs(&folder_of(&target.path));
    }
    let mut staged = Vec::with_capacity(targets.len());
    for target in targets {
        let mut file = Staged::create(&target.path, target.placement)?;
        target
            .pieces
            .iter()
            .flat_map(|piece| piece.chunks(WRITE_CHUNK_BYTES))
            .try_for_each(|chunk| file.file().write_all(chunk))
            .and_then(|_| file.file().sync_all())
            .map_err(|e| Error::io(&target.path, e))?;
        staged.push(file);
    }
    let mut placed: Vec<&Path> = Vec::new();
    for (file, target) in staged.into_iter().zip(targets) {
        if let Err(error) = file.place(&target.path, target.placement) {
            for path in placed {
                let _ = std::fs::remove_file(path);
            }
            return Err(error);
        }
        if target.placement == Placement::New {
            placed.push(&target.path);
        }
    }
    for target in targets {
        // Makes the new names themselves survive a power loss; a folder that cannot be
        // opened for this (no read permission) still has the files.
        if let Ok(folder) = File::open(folder_of(&target.path)) {
            let _ = folder.sync_all();
        }
    }
    Ok(())
}

/// A file being written: unnamed where the filesystem allows, else under a temporary name that
/// the signal handler knows.
enum Staged {
    Unnamed(File),
    Named { file: File, name: TemporaryName },
}

impl Staged {
    fn create(target: &Path, placement: Placement) -> Result<Staged> {
        let folder = folder_of(target);
        // A replaced file keeps its permissions; a new one gets 0666 less the umask.
        let kept = match placement {
            Placement::Replace => std::fs::metadata(target)
                .ok()
                .map(|m| m.permissions().mode() & 0o7777),
            Placement::New => None,
        };
        let unnamed = std::fs::OpenOptions::new()
            .write(true)
            .custom_flags(rustix::fs::OFlags::TMPFILE.bits() as i32)
            .mode(0o666)
            .open(&folder);
        let mut staged = match unnamed {
            Ok(file) => Staged::Unnamed(file),
            // Filesystems without O_TMPFILE (and kernels before 3.11) get a named file.
            Err(e)
                if matches!(
                    e.raw_os_error(),
                    Some(code) if [rustix::io::Errno::OPNOTSUPP, rustix::io::Errno::ISDIR, rustix::io::Errno::INVAL, rustix::io::Errno::NOENT]
                        .contains(&rustix::io::Errno::from_raw_os_error(code))
                ) && folder.is_dir() =>
            {
                let name = TemporaryName::beside(target);
                let file = std::fs::OpenOptions::new()
                    .write(true)
                    .create_new(true)
                    .mode(0o666)
                    .open(name.path())
                    .map_err(|e| Error::io(target, e))?;
                Staged::Named { file, name }
            }
            Err(e) => return Err(Error::io(target, e)),
        };
        if let Some(mode) = kept {
            staged
                .file()
                .set_permissions(std::fs::Permissions::from_mode(mode))
                .map_err(|e| Error::io(target, e))?;
        }
        Ok(staged)
    }

    fn file(&mut self) -> &mut File {
        match self {
            Staged::Unnamed(file) | Staged::Named { file, .. } => file,
        }
    }

    /// Puts the written file at `target`.
    fn place(self, target: &Path, placement: Placement) -> Result<()> {
        match (self, placement) {
            (Staged::Unnamed(file), Placement::New) => {
                link_unnamed(&file, target).map_err(|e| Error::io(target, e))
            }
            (Staged::Unnamed(file), Placement::Replace) => {
                // Straight to the target when it does not exist (nothing is ever named
                // otherwise), else under a temporary name renamed over it at once.
                match link_unnamed(&file, target) {
                    Ok(()) => return Ok(()),
                    Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                    Err(e) => return Err(Error::io(target, e)),
                }
                let name = TemporaryName::beside(target);
                link_unnamed(&file, name.path()).map_err(|e| Error::io(target, e))?;
                name.rename_to(target)
            }
            (Staged::Named { name, .. }, Placement::New) => {
                // A hard link fails if the target appeared meanwhile, where a rename would
                // replace it.
                std::fs::hard_link(name.path(), target).map_err(|e| Error::io(target, e))?;
                drop(name);
                Ok(())
            }
            (Staged::Named { name, .. }, Placement::Replace) => name.rename_to(target),
        }
    }
}

/// Gives the unnamed (`O_TMPFILE`) `file` the name `target`, which must not exist.
fn link_unnamed(file: &File, target: &Path) -> std::io::Result<()> {
    use rustix::fs::{linkat, AtFlags, CWD};
    use std::os::fd::AsRawFd;
    let proc_path = format!("/proc/self/fd/{}", file.as_raw_fd());
    match linkat(
        CWD,
        proc_path.as_str(),
        CWD,
        target,
        AtFlags::SYMLINK_FOLLOW,
    ) {
        Ok(()) => Ok(()),
        // No /proc: AT_EMPTY_PATH links the descriptor itself (needs CAP_DAC_READ_SEARCH).
        Err(rustix::io::Errno::NOENT) => {
            linkat(file, "", CWD, target, AtFlags::EMPTY_PATH).map_err(Into::into)
        }
        Err(e) => Err(e.into()),
    }
}

/// A temporary name beside a target (`.<name>.tbn-<pid>-<n>.tmp`), known to the signal handler
/// for as long as it exists and removed when dropped.
struct TemporaryName {
    path: PathBuf,
}

impl TemporaryName {
    fn beside(target: &Path) -> TemporaryName {
        static COUNTER: AtomicU32 = AtomicU32::new(0);
        let name = target
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let short: String = name.chars().take(64).collect();
        let path = folder_of(target).join(format!(
            ".{short}.tbn-{}-{}.tmp",
            std::process::id(),
            COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        temporaries().push(path.clone());
        TemporaryName { path }
    }

    fn path(&self) -> &Path {
        &self.path
    }

    /// The process id in a file name of the form [`TemporaryName::beside`] gives, if it is one.
    fn process_of(file_name: &str) -> Option<u32> {
        let inner = file_name.strip_prefix('.')?.strip_suffix(".tmp")?;
        let (_, numbers) = inner.rsplit_once(".tbn-")?;
        let (pid, n) = numbers.split_once('-')?;
        let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
        (digits(pid) && digits(n))
            .then(|| pid.parse().ok())
            .flatten()
    }

    fn rename_to(self, target: &Path) -> Result<()> {
        std::fs::rename(&self.path, target).map_err(|e| Error::io(target, e))
        // Dropped here: a failed rename removes the temporary name.
    }
}

impl Drop for TemporaryName {
    fn drop(&mut self) {
        let mut names = temporaries();
        let _ = std::fs::remove_file(&self.path);
        if let Some(at) = names.iter().position(|p| *p == self.path) {
            names.swap_remove(at);
        }
    }
}

/// Removes from `folder` the temporary names ([`TemporaryName`]) of tbn processes that have
/// ended, once per folder and process: what a `SIGKILL` between a replacement's link and its
/// rename leaves. A name is removed only when its process id is not running (in this process's
/// view of `/proc`); a name of a live process, or a file that only looks like one, is left.
fn remove_names_left_by_ended_runs(folder: &Path) {
    static SWEPT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
    let mut swept = SWEPT
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if swept.iter().any(|f| f == folder) || !Path::new("/proc/self").exists() {
        return;
    }
    swept.push(folder.to_path_buf());
    let Ok(entries) = std::fs::read_dir(folder) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(TemporaryName::process_of) else {
            continue;
        };
        if pid != std::process::id() && !Path::new("/proc").join(pid.to_string()).exists() {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The temporary names that exist now. The lock is held while a name is removed, so the signal
/// thread never sees a name that is half gone.
fn temporaries() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    static NAMES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
    NAMES
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Makes a write past the file-size limit (`ulimit -f`) fail with `EFBIG` ("File too large"),
/// an error the writers report and clean up after, instead of SIGXFSZ ending the process with
/// no message and a temporary file left. (A caught signal makes the write fail; the handler
/// does nothing else.) SIGPIPE is left as it is. For binaries, once, before anything is written.
pub fn file_size_limit_as_error() -> Result<()> {
    let caught = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGXFSZ, caught)
        .map(|_| ())
        .map_err(|e| Error::io("the SIGXFSZ handler", e))
}

/// Starts a thread that, when SIGINT, SIGTERM or SIGHUP arrives, removes the temporary names of
/// writes in progress and then ends the process as the signal would have (exit status and
/// all). For binaries; a library leaves signals to its application. Unnamed files need none of
/// this: the kernel drops them with the process.
pub fn remove_temporary_files_on_signals() -> Result<()> {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
        .map_err(|e| Error::io("signal handlers", e))?;
    tbn::ensure_room_for_threads(1, "the signal thread")?;
    std::thread::Builder::new()
        .name("tbn-signals".into())
        .spawn(move || {
            if let Some(signal) = signals.forever().next() {
                let names = temporaries();
                for name in names.iter() {
                    let _ = std::fs::remove_file(name);
                }
                // Ends the process with the lock held: no new name can appear meanwhile.
                let _ = signal_hook::low_level::emulate_default_handler(signal);
                std::process::exit(128 + signal);
            }
        })
        .map_err(|e| match e.kind() {
            // No room for one more thread (an address-space or thread limit).
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::OutOfMemory => {
                Error::OutOfMemory(format!("cannot start the signal thread: {e}"))
            }
            _ => Error::io("signal handlers", e),
        })?;
    Ok(())
}

/// The folder a path lives in (`.` for a bare file name).
pub(crate) fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

#[cfg(test)]
mod tests {
    use super::TemporaryName;

    #[test]
    fn the_process_of_a_temporary_name_is_read_back_and_other_names_are_not_ones() {
        let name = TemporaryName::beside(std::path::Path::new("folder/out.tbn-7-1.glb"));
        let file_name = name.path().file_name().unwrap().to_str().unwrap();
        assert_eq!(
            TemporaryName::process_of(file_name),
            Some(std::process::id())
        );
        for other in [
            "out.glb",
            ".out.glb.tmp",
            ".out.glb.tbn-12.tmp",
            ".out.glb.tbn-12-.tmp",
            ".out.glb.tbn-x-1.tmp",
            "out.glb.tbn-12-1.tmp",
            ".out.glb.tbn-12-1.tmp~",
        ] {
            assert_eq!(TemporaryName::process_of(other), None, "{other}");
        }
        assert_eq!(
            TemporaryName::process_of(".a.tbn-9-9.tbn-12-3.tmp"),
            Some(12)
        );
    }
}
