//! The file layer's error: what is wrong with a file, a path or a mesh in it, each naming the
//! file; a failure of the library underneath is carried as [`Error::Library`].

use std::path::PathBuf;
use tbn::MeshProblem;

/// Every error reading or writing a mesh file reports. The `Display` form is one line that names
/// the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The file could not be parsed or breaks its format's rules.
    #[error("{}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing the file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A mesh in the file fails tbn's validation; `context` names the file and primitive.
    #[error("{context}: {problem}")]
    InvalidMesh {
        /// The file and primitive.
        context: String,
        /// What is wrong.
        problem: MeshProblem,
    },
    /// The system refused the memory reading or writing the file needs.
    #[error("out of memory: {0}")]
    OutOfMemory(String),
    /// Something asked of the file layer that is not possible (an output that is the input, a
    /// folder, a name the format does not allow).
    #[error("{0}")]
    Usage(String),
    /// The library failed underneath (its error names the mesh).
    #[error(transparent)]
    Library(#[from] tbn::Error),
}

impl Error {
    /// An [`Error::Format`] for `path`.
    pub fn format(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        Error::Format {
            path: path.into(),
            message: message.into(),
        }
    }

    /// An [`Error::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }

    /// Whether the system refused memory, in the file layer or in the library.
    pub fn is_out_of_memory(&self) -> bool {
        matches!(
            self,
            Error::OutOfMemory(_) | Error::Library(tbn::Error::OutOfMemory(_))
        )
    }

    /// The mesh problem, whether the file layer or the library found it.
    pub fn mesh_problem(&self) -> Option<&MeshProblem> {
        match self {
            Error::InvalidMesh { problem, .. }
            | Error::Library(tbn::Error::InvalidMesh { problem, .. }) => Some(problem),
            _ => None,
        }
    }
}

/// Shorthand for results with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
