//! The C library as engines take it: `scripts/install-capi` into an empty prefix, then a C
//! program (tests/c/app.c) built from what was installed alone, through CMake's
//! `find_package(tbn CONFIG REQUIRED)` and through pkg-config (shared, and `--static` with the
//! archive), and run. Also what `libtbn.a` exports: tbn's C functions and nothing C-named of
//! anyone else's (no bundled C or C++ library that could replace an engine's own copy).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

fn run(command: &mut Command) -> Output {
    let shown = format!("{command:?}");
    let output = command.output().unwrap_or_else(|e| {
        panic!("cannot run {shown}: {e} (scripts/test installs what it needs)")
    });
    assert!(
        output.status.success(),
        "{shown} failed:\n{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    output
}

/// One installation per test process (the release build it makes is shared).
fn prefix() -> &'static Path {
    static PREFIX: OnceLock<PathBuf> = OnceLock::new();
    PREFIX.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        run(Command::new(root.join("scripts/install-capi")).arg(&dir));
        dir
    })
}

fn app_source() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/c")
}

/// Runs a built app and checks what it printed.
fn run_app(app: &Path) {
    let out = run(&mut Command::new(app));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&format!("tbn {}", env!("CARGO_PKG_VERSION"))),
        "{text}"
    );
    eprintln!("{}: {}", app.display(), text.trim());
}

/// The shared libraries an executable names (readelf's NEEDED entries).
fn needed(binary: &Path) -> String {
    let out = run(Command::new("readelf").arg("-d").arg(binary));
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.contains("(NEEDED)"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn the_installed_package_has_its_files() {
    let lib = prefix().join("lib");
    for file in [
        "libtbn.a",
        "libtbn.so",
        "libtbn.so.0",
        concat!("libtbn.so.", env!("CARGO_PKG_VERSION")),
        "pkgconfig/tbn.pc",
        "cmake/tbn/tbnConfig.cmake",
        "cmake/tbn/tbnConfigVersion.cmake",
    ] {
        assert!(lib.join(file).exists(), "lib/{file} is missing");
    }
    assert!(prefix().join("include/tbn.h").is_file());
    let dynamic = run(Command::new("readelf").arg("-d").arg(lib.join("libtbn.so")));
    let dynamic = String::from_utf8_lossy(&dynamic.stdout);
    assert!(
        dynamic.contains("Library soname: [libtbn.so.0]"),
        "{dynamic}"
    );
    assert!(!dynamic.contains("libstdc++"), "{dynamic}");
    let sections = run(Command::new("readelf").arg("-S").arg(lib.join("libtbn.so")));
    assert!(
        !String::from_utf8_lossy(&sections.stdout).contains(".debug_info"),
        "libtbn.so carries debug info"
    );
}

#[test]
fn a_cmake_build_finds_tbn_and_links_both_libraries() {
    let build = tempfile::tempdir().unwrap();
    run(Command::new("cmake")
        .arg("-S")
        .arg(app_source())
        .arg("-B")
        .arg(build.path())
        .arg(format!("-DCMAKE_PREFIX_PATH={}", prefix().display())));
    run(Command::new("cmake").arg("--build").arg(build.path()));
    let static_app = build.path().join("app");
    assert!(
        !needed(&static_app).contains("libtbn"),
        "{}",
        needed(&static_app)
    );
    run_app(&static_app);
    let shared_app = build.path().join("app_shared");
    assert!(
        needed(&shared_app).contains("libtbn.so.0"),
        "{}",
        needed(&shared_app)
    );
    run_app(&shared_app);
}

#[test]
fn a_pkg_config_build_links_shared_and_static() {
    let dir = tempfile::tempdir().unwrap();
    let pkg_config = |args: &[&str]| -> Vec<String> {
        let out = run(Command::new("pkg-config")
            .args(args)
            .arg("tbn")
            .env("PKG_CONFIG_PATH", prefix().join("lib/pkgconfig")));
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .map(str::to_string)
            .collect()
    };
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let source = app_source().join("app.c");
    let shared = dir.path().join("app_shared");
    run(Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"])
        .arg(&source)
        .args(pkg_config(&["--cflags", "--libs"]))
        .arg(format!("-Wl,-rpath,{}", prefix().join("lib").display()))
        .args(["-lm", "-o"])
        .arg(&shared));
    assert!(
        needed(&shared).contains("libtbn.so.0"),
        "{}",
        needed(&shared)
    );
    run_app(&shared);
    // --static: the archive, then what Libs.private says it needs.
    let static_libs: Vec<String> = pkg_config(&["--static", "--libs"])
        .into_iter()
        .map(|flag| {
            if flag == "-ltbn" {
                "-l:libtbn.a".into()
            } else {
                flag
            }
        })
        .collect();
    let linked = dir.path().join("app_static");
    run(Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror"])
        .arg(&source)
        .args(pkg_config(&["--cflags"]))
        .args(static_libs)
        .args(["-o"])
        .arg(&linked));
    assert!(!needed(&linked).contains("libtbn"), "{}", needed(&linked));
    run_app(&linked);
}

/// Whether `name` is a symbol a Rust static library may export besides tbn's own: Rust-mangled
/// names (legacy `_ZN...17h<hash>E`, v0 `_R`), LLVM's private constants, and the compiler
/// runtime's builtins (`__muldc3`, ... as libgcc has them).
fn rust_runtime_symbol(name: &str) -> bool {
    // LLVM's suffix on symbols it promoted from internal (`.llvm.<digits>`).
    let name = name.split(".llvm.").next().unwrap_or(name);
    let legacy_rust = name.starts_with("_ZN")
        && name.len() > 20
        && name.ends_with('E')
        && name[name.len() - 20..name.len() - 17] == *"17h";
    legacy_rust
        || name.starts_with("_R")
        || name.starts_with("anon.")
        || name.starts_with("DW.ref.rust_eh_personality")
        || (name.starts_with("__")
            && name[2..]
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_'))
}

#[test]
fn the_archive_exports_only_tbn_functions_as_c_symbols() {
    let archive = prefix().join("lib/libtbn.a");
    let out = run(Command::new("nm")
        .args(["-g", "--defined-only", "--no-sort"])
        .arg(&archive));
    let text = String::from_utf8_lossy(&out.stdout);
    let mut tbn_functions = Vec::new();
    let mut foreign = Vec::new();
    for line in text.lines() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        let [_, kind, name] = fields[..] else {
            continue;
        };
        if kind == "W" || kind == "V" && name.starts_with("DW.ref.") {
            continue;
        }
        if name.starts_with("tbn_") {
            tbn_functions.push(name.to_string());
        } else if !rust_runtime_symbol(name) {
            foreign.push(format!("{kind} {name}"));
        }
    }
    foreign.sort();
    foreign.dedup();
    assert!(
        foreign.is_empty(),
        "libtbn.a exports {} foreign C symbols: {:?}",
        foreign.len(),
        &foreign[..foreign.len().min(20)]
    );
    let header = std::fs::read_to_string(prefix().join("include/tbn.h")).unwrap();
    for function in &tbn_functions {
        assert!(
            header.contains(&format!("{function}(")),
            "{function} is exported but not in tbn.h"
        );
    }
    eprintln!(
        "libtbn.a: {} tbn_* functions, nothing else C-named",
        tbn_functions.len()
    );
}
