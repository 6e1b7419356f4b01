//! Inputs the fuzzers (scripts/fuzz) found crashing, kept as regression tests: each must load
//! to a clean error, not a panic (caught or not).

#[test]
fn fuzz_crashers_are_clean_errors() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-regressions");
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let bytes = std::fs::read(&path).unwrap();
        let limits = tbn_formats::Limits {
            max_file_bytes: 1 << 20,
            max_elements: 1 << 16,
            max_json_bytes: 1 << 20,
        };
        let error = tbn_formats::load_bytes(&path, &bytes, &limits)
            .expect_err("a crasher is not a valid file")
            .to_string();
        // The loader turns third-party panics into "... (panic message)" errors as a backstop;
        // a fixed crasher must be refused before any panic.
        assert!(
            !error.contains("missing object ("),
            "{}: still panics inside: {error}",
            path.display()
        );
        checked += 1;
    }
    assert!(checked >= 1);
}
