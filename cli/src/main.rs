//! The `tbn` command line: a thin edge over the library. Exit codes: 0 success, 1 verification
//! mismatch, 2 bad input or I/O error.

use crate::args::{Cli, Command};
use crate::compare::{compare, CompareLimits};
use crate::generate::generate;
use crate::info::{devices, info};
use crate::preview::{preview, Camera};
use crate::run::run;
use clap::Parser;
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
        writeln!(crate::output::stdout(), $($arg)*)?
    }};
}

mod args;
mod backend;
mod batch;
mod compare;
mod generate;
mod info;
mod normal_maps;
mod output;
mod preview;
mod progress;
mod report;
mod run;
mod scene_graph;
mod threads;
mod verify;

fn main() -> ExitCode {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    malloc_settings_read_at_start();
    tbn_formats::install_panic_hook();
    if let Err(error) = tbn_formats::file_size_limit_as_error() {
        eprintln!("tbn: warning: {error}");
    }
    let cli = Cli::parse();
    let result = start_worker_threads()
        .and_then(
            |()| match tbn_formats::remove_temporary_files_on_signals() {
                Err(error) if error.is_out_of_memory() => Err(error.into()),
                Err(error) => {
                    eprintln!("tbn: warning: {error}");
                    Ok(())
                }
                Ok(()) => Ok(()),
            },
        )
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
            None => match &cli.run.out_dir {
                Some(out_dir) => crate::batch::run(&cli.run, out_dir),
                None => run(&cli.run),
            },
        });
    match result {
        Ok(code) => code,
        Err(error) => {
            if is_broken_pipe(&error) {
                return ExitCode::SUCCESS;
            }
            // A verification mismatch is 1; bad input, I/O and everything else 2.
            let code = if error.downcast_ref::<crate::verify::Mismatch>().is_some() {
                1
            } else {
                2
            };
            eprintln!(
                "tbn: {}",
                tbn_formats::printable(&crate::output::one_line(&error), 2000)
            );
            ExitCode::from(code)
        }
    }
}

/// tbn runs itself again, once, with one malloc heap for all threads (`MALLOC_ARENA_MAX=1`;
/// glibc reads it only as a process starts; if that cannot be done the run goes on as it is):
/// - Memory one thread frees is then memory the next allocation on any thread reuses. With a
///   heap per thread, the arrays the workers make and the ones the main thread makes after
///   them take fresh pages each: a 1M-triangle `.glb` touched 207 MB in 50,200 page faults
///   against 160 MB in 38,400 with one heap, and ran in 0.31-0.36 s against 0.26-0.33 s
///   (`docs/performance.md`). tbn's parallel steps allocate per block of work, not per item:
///   a batch of 40 small files ran as fast with one heap as with one per thread.
/// - Under an address-space limit (`ulimit -v`), glibc's per-thread heaps (64 MiB of address
///   space each, reserved when a thread first allocates, or not, depending on what is left at
///   that moment) make the memory checks guesses (the same run finished, was refused or aborted
///   from one try to the next).
///
/// Transparent huge pages (`GLIBC_TUNABLES=glibc.malloc.hugetlb=1`) are left to the caller:
/// they save most of the page faults of a warm machine, but in a virtual machine that hands
/// free memory back to its host (free-page reporting) a fresh 2 MiB page costs about 3 ms per
/// MB against 0.6 ms in 4 KiB pages, and a 1M-triangle run took twice as long with them there
/// (`docs/performance.md`).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn malloc_settings_read_at_start() {
    use std::os::unix::process::CommandExt;
    if std::env::var_os("MALLOC_ARENA_MAX").is_some() {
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
    command.args(arguments);
    command.env("MALLOC_ARENA_MAX", "1");
    // `exec` returns only when it failed.
    let _ = command.exec();
}

/// Starts the worker threads, as many as the cores (or `RAYON_NUM_THREADS`) and an
/// address-space limit allow ([`crate::threads::worker_threads`]); one that cannot start is an
/// out-of-memory error, not a panic inside the first parallel step.
fn start_worker_threads() -> anyhow::Result<()> {
    let threads = crate::threads::worker_threads();
    let named = match threads {
        1 => "the worker thread".to_string(),
        n => format!("{n} worker threads"),
    };
    tbn::ensure_room_for_threads(threads, &named)?;
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build_global()
        .map_err(|error| Error::OutOfMemory(format!("cannot start {named}: {error}")))?;
    // Every worker has run a job once this returns, so each has mapped its signal stack: the
    // threads started after it are checked against what is left.
    crate::threads::touch_worker_heaps();
    Ok(())
}

fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
