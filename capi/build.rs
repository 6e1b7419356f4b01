//! libtbn.so's SONAME: `libtbn.so.MAJOR`, so that programs linked against it find the ABI they
//! were built for (scripts/install-capi installs the links).

fn main() {
    let target_os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if matches!(
        target_os.as_str(),
        "linux" | "freebsd" | "netbsd" | "openbsd" | "dragonfly"
    ) {
        let major = std::env::var("CARGO_PKG_VERSION_MAJOR").expect("set by cargo");
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libtbn.so.{major}");
    }
}
