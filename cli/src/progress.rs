//! Progress on stderr for long computations.

use indicatif::ProgressBar;
use std::path::Path;
use std::time::Duration;

/// Meshes at least this large get a spinner of their own while they compute.
const SPINNER_TRIANGLES: usize = 2_000_000;

/// A spinner on stderr for a large mesh (hidden for small ones and when stderr is not a
/// terminal).
pub(crate) fn spinner_for(triangles: usize, path: &Path) -> ProgressBar {
    if triangles < SPINNER_TRIANGLES {
        return ProgressBar::hidden();
    }
    let spinner = ProgressBar::new_spinner();
    spinner.set_message(format!("{}: {triangles} triangles", path.display()));
    spinner.enable_steady_tick(Duration::from_millis(120));
    spinner
}
