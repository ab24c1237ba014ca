//! The library's own test harness is off (`[lib] test = false` in Cargo.toml: it held no test
//! and cost a full opt-level-3 build of the crate), so a unit test written in `src/` would
//! never run. This fails naming the file if one appears: move it to runtime/conformance/tests/.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_unit_tests_in_src_where_the_lib_harness_is_off() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("../src");
    let mut files = vec![];
    rust_files(&src, &mut files);
    assert!(
        files.len() > 10,
        "found only {} files under {src:?}",
        files.len()
    );
    let with_tests: Vec<_> = files
        .iter()
        .filter(|f| {
            let text = std::fs::read_to_string(f).unwrap();
            text.contains("#[test]") || text.contains("#[cfg(test)]")
        })
        .collect();
    assert!(
        with_tests.is_empty(),
        "unit tests in {with_tests:?} never run (runtime's [lib] test = false): move them to \
         runtime/conformance/tests/"
    );
}
