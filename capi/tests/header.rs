//! include/tbn.h is what cbindgen makes of capi/src with capi/cbindgen.toml: regenerates it
//! and fails on any difference (TBN_BLESS=1 writes it instead).

use std::path::Path;

#[test]
fn the_committed_header_is_what_cbindgen_generates() {
    let crate_dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(crate_dir.join("cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen failed")
        .write(&mut generated);
    let header = crate_dir.join("../include/tbn.h");
    if std::env::var("TBN_BLESS").is_ok_and(|v| v == "1") {
        std::fs::write(&header, &generated).unwrap();
    }
    let committed = std::fs::read(&header).unwrap_or_default();
    assert!(
        committed == generated,
        "include/tbn.h differs from what cbindgen generates; run TBN_BLESS=1 cargo test -p tbn-capi --test header"
    );
}
