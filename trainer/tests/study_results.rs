//! The committed study (`results/study-town07/`) is reproducible from its own files:
//! `reins study --report` on a copy of it (runs, command line, encoder; no working folder)
//! writes the committed report.md byte for byte. A failure means either the committed runs
//! and report.md were committed out of step (rebuild the report with `reins study --report
//! --out results/study-town07` and commit it) or a change to the report code altered the
//! report (then do the same, and say in the commit what changed).

use std::path::{Path, PathBuf};
use std::process::Command;

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let to = dst.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to);
        } else {
            std::fs::copy(e.path(), to).unwrap();
        }
    }
}

#[test]
fn the_committed_study_report_rebuilds_bit_for_bit() {
    let committed = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../results/study-town07");
    let report = committed.join("report.md");
    assert!(
        report.exists(),
        "{} is missing: the study's results must be committed with their report",
        report.display()
    );
    let copy = tempfile::tempdir().unwrap();
    copy_dir(&committed.join("runs"), &copy.path().join("runs"));
    let o = Command::new(env!("CARGO_BIN_EXE_reins"))
        .args(["study", "--report", "--out"])
        .arg(copy.path())
        .output()
        .expect("reins study starts");
    assert!(
        o.status.success(),
        "reins study --report failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let want = std::fs::read_to_string(&report).unwrap();
    let got = std::fs::read_to_string(copy.path().join("report.md")).unwrap();
    assert!(
        want == got,
        "report.md rebuilt from the committed runs differs from the committed one\n\
         --- committed\n{want}\n--- rebuilt\n{got}"
    );
}
