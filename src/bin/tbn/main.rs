//! The `tbn` command line: a thin edge over the library. Exit codes: 0 success, 1 verification
//! mismatch, 2 bad input or I/O error.

use crate::args::{Cli, Command};
use crate::compare::{compare, CompareLimits};
use crate::generate::generate;
use crate::info::{devices, info};
use crate::preview::{preview, Camera};
use crate::run::run;
use clap::Parser;
use std::io::Write;
use std::process::ExitCode;
use tbn::Error;

/// `eprintln!` that never panics: a stderr that cannot be written (`2>/dev/full`) loses the
/// message but not the exit code. Defined before the modules so that every one of them uses it.
macro_rules! eprintln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// `println!` whose failure is an error naming standard output (a full disk, a closed pipe).
macro_rules! println {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(crate::stdout(), $($arg)*)?
    }};
}

mod args;
mod backend;
mod batch;
mod compare;
mod generate;
mod info;
mod preview;
mod report;
mod run;

fn main() -> ExitCode {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    one_malloc_heap_under_an_address_space_limit();
    tbn::io::install_panic_hook();
    let cli = Cli::parse();
    let result = start_worker_threads()
        .and_then(|()| match tbn::io::remove_temporary_files_on_signals() {
            Err(error @ Error::OutOfMemory(_)) => Err(error.into()),
            Err(error) => {
                eprintln!("tbn: warning: {error}");
                Ok(())
            }
            Ok(()) => Ok(()),
        })
        .and_then(|()| match &cli.command {
            Some(Command::Info {
                input,
                json,
                limits,
            }) => info(input, *json, &limits.limits()),
            Some(Command::Devices) => devices(),
            Some(Command::Preview {
                input,
                output,
                size,
                yaw,
                pitch,
                algorithm,
                device,
                target,
                weight,
                limits,
            }) => preview(
                input,
                output,
                &Camera {
                    size: *size,
                    yaw: *yaw,
                    pitch: *pitch,
                },
                *algorithm,
                device,
                target.map(|t| (t, *weight)),
                &limits.limits(),
            ),
            Some(Command::Compare {
                a,
                b,
                max_angle,
                min_w_agreement,
                any_positions,
                json,
                limits,
            }) => compare(
                a,
                b,
                &CompareLimits {
                    max_angle: *max_angle,
                    min_w_agreement: *min_w_agreement,
                    check_positions: !*any_positions,
                },
                *json,
                &limits.limits(),
            ),
            Some(Command::Generate {
                kind,
                output,
                triangles,
            }) => generate(*kind, output, *triangles),
            None => run(&cli.run),
        });
    match result {
        Ok(code) => code,
        Err(error) => {
            if is_broken_pipe(&error) {
                return ExitCode::SUCCESS;
            }
            let code = match error.downcast_ref::<Error>() {
                Some(Error::Mismatch(_)) => 1,
                _ => 2,
            };
            eprintln!("tbn: {}", tbn::io::printable(&one_line(&error), 2000));
            ExitCode::from(code)
        }
    }
}

/// Under an address-space limit (`ulimit -v`) glibc's per-thread malloc heaps (64 MiB of address
/// space each, reserved when a thread first allocates, or not, depending on what is left at that
/// moment) make the memory checks guesses: the same run finished, was refused or aborted from
/// one try to the next. With one heap for all threads (`MALLOC_ARENA_MAX=1`, which glibc reads
/// only as a process starts) the checks see the address space as it is, so tbn runs itself again
/// with it, once. If that cannot be done the run goes on as it is.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn one_malloc_heap_under_an_address_space_limit() {
    use std::os::unix::process::CommandExt;
    if tbn::memory::address_space_limit().is_none()
        || std::env::var_os("MALLOC_ARENA_MAX").is_some()
    {
        return;
    }
    let Ok(executable) = std::env::current_exe() else {
        return;
    };
    let mut arguments = std::env::args_os();
    let mut command = std::process::Command::new(executable);
    if let Some(name) = arguments.next() {
        command.arg0(name);
    }
    // `exec` returns only when it failed.
    let _ = command.args(arguments).env("MALLOC_ARENA_MAX", "1").exec();
}

/// Starts the worker threads, as many as the cores (or `RAYON_NUM_THREADS`) and an
/// address-space limit allow ([`tbn::memory::worker_threads`]); one that cannot start is an
/// out-of-memory error, not a panic inside the first parallel step.
fn start_worker_threads() -> anyhow::Result<()> {
    let threads = tbn::memory::worker_threads();
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|error| {
            Error::OutOfMemory(format!("cannot start {threads} worker threads: {error}")).into()
        })
}

/// The error and its causes on one line.
fn one_line(error: &anyhow::Error) -> String {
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
    let library = error
        .chain()
        .find_map(|cause| cause.downcast_ref::<Error>());
    match library {
        Some(Error::InvalidMesh {
            problem: tbn::error::MeshProblem::TooLarge { .. },
            ..
        }) => " (raise it with --max-elements)",
        Some(Error::Unsupported(message)) if message.contains("maxStorageBufferRange") => {
            "; use --backend cpu"
        }
        _ => "",
    }
}

/// Standard output, whose write errors name it ("standard output: No space left on device").
fn stdout() -> impl Write {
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

fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
