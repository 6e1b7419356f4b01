//! What the commands print: standard output (whose write errors name it) and errors as one
//! line with the advice the command line can give.

use std::io::Write;
use tbn::Error;

/// Standard output, whose write errors name it ("standard output: No space left on device").
pub(crate) fn stdout() -> impl Write {
    struct Named(std::io::StdoutLock<'static>);
    impl Write for Named {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.write(bytes).map_err(name_stdout)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            self.0.flush().map_err(name_stdout)
        }
    }
    fn name_stdout(error: std::io::Error) -> std::io::Error {
        std::io::Error::new(error.kind(), format!("standard output: {error}"))
    }
    Named(std::io::stdout().lock())
}

/// The error and its causes on one line.
pub(crate) fn one_line(error: &anyhow::Error) -> String {
    let mut text = error.to_string();
    for cause in error.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text.push_str(advice(error));
    text.replace(['\n', '\r'], " ")
}

/// What the command line can do about a library error (the library's messages give none).
fn advice(error: &anyhow::Error) -> &'static str {
    for cause in error.chain() {
        let problem = match (
            cause.downcast_ref::<tbn_formats::Error>(),
            cause.downcast_ref::<Error>(),
        ) {
            (Some(file), _) => file.mesh_problem(),
            (None, Some(Error::InvalidMesh { problem, .. })) => Some(problem),
            (None, Some(Error::Unsupported(message)))
                if message.contains("maxStorageBufferRange") =>
            {
                return "; use --backend cpu";
            }
            _ => None,
        };
        if let Some(tbn::MeshProblem::TooLarge { .. }) = problem {
            return " (raise it with --max-elements)";
        }
    }
    ""
}
