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

/// The `## title` section of a markdown text, trimmed, without its heading.
fn section<'a>(md: &'a str, title: &str) -> &'a str {
    let head = format!("## {title}\n");
    let at = md
        .find(&head)
        .unwrap_or_else(|| panic!("report.md has no {head:?}"));
    let body = &md[at + head.len()..];
    body[..body.find("\n## ").unwrap_or(body.len())].trim()
}

/// The README's study block is the committed report's headline tables. A failure means the
/// report changed without the README: run `bash scripts/readme-results.sh` and commit both.
#[test]
fn the_readme_shows_the_committed_study_tables() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let report = std::fs::read_to_string(root.join("results/study-town07/report.md")).unwrap();
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let (begin, end) = ("<!-- study:begin -->\n", "\n<!-- study:end -->");
    let start = readme
        .find(begin)
        .expect("README.md has the <!-- study:begin --> marker")
        + begin.len();
    let stop = readme[start..]
        .find(end)
        .expect("README.md has the <!-- study:end --> marker")
        + start;
    let header = report
        .lines()
        .nth(2)
        .expect("report.md has its header line")
        .trim()
        .replace("rebuilds this file from DIR", "rebuilds report.md from DIR");
    let want = [
        header.as_str(),
        "### Convergence",
        section(&report, "Convergence"),
        "### Against the paper",
        section(&report, "Against the paper's headline results (SPEC §8)"),
        "### How the evaluation episodes ended",
        section(&report, "How the evaluation episodes ended"),
    ]
    .join("\n\n");
    assert!(
        readme[start..stop] == want,
        "README.md's study block differs from results/study-town07/report.md; run \
         `bash scripts/readme-results.sh`\n--- README\n{}\n--- report\n{want}",
        &readme[start..stop]
    );
}
