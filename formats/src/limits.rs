//! Caps on what a loader accepts.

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
