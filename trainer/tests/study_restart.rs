//! A study stopped at any moment and started again finishes with the same results
//! as one never stopped. Runs the real `reins study` binary twice on the tiny preset and the
//! default map: once straight through, once killed (SIGKILL) while its first run is training
//! and then restarted; the report, every run's policy file and evaluation, and the training
//! curves (all but the timing columns) must be identical. Also pins the results folder's
//! layout: a run appears there whole, only once evaluated.

use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const CONFIGS: &str = "rel-0.5,fix-101";

fn study(out: &Path, work: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_reins"));
    c.args([
        "study",
        "--configs",
        CONFIGS,
        "--seeds",
        "1",
        "--preset",
        "tiny",
        "--steps",
        "2048",
        "--episodes",
        "1",
        "--threads",
        "1",
        "--out",
    ])
    .arg(out)
    .arg("--work")
    .arg(work)
    .env("REINS_REVISION", "study-restart-test")
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::null());
    c
}

fn run_to_end(out: &Path, work: &Path) {
    let o = study(out, work)
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("reins study starts");
    let err = String::from_utf8_lossy(&o.stderr);
    let tail: String = err.lines().rev().take(15).collect::<Vec<_>>().join("\n");
    assert!(
        o.status.success(),
        "reins study failed on {}:\n{tail}",
        out.display()
    );
}

/// Kills `child` once the first run has a checkpoint past the start, i.e. mid-training.
fn kill_mid_training(mut child: Child, work: &Path) -> bool {
    let latest = work.join("runs/rel-0.5-s0/ckpt/LATEST");
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(120) {
        if let Ok(name) = std::fs::read_to_string(&latest) {
            if name.trim() != "u000000" {
                child.kill().unwrap();
                child.wait().unwrap();
                return true;
            }
        }
        if child.try_wait().unwrap().is_some() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().ok();
    panic!("the first run never checkpointed within 120 s");
}

fn curve_without_timing(p: &Path) -> Vec<String> {
    // The last three columns are env steps/s, rollout and update seconds.
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            f[..f.len() - 3].join(",")
        })
        .collect()
}

#[test]
fn a_killed_and_restarted_study_matches_an_uninterrupted_one() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let (wa, wb) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    run_to_end(a.path(), wa.path());

    let child = study(b.path(), wb.path()).spawn().unwrap();
    let killed = kill_mid_training(child, wb.path());
    assert!(
        killed,
        "the study finished before it could be killed mid-training"
    );
    assert!(
        !b.path().join("runs/rel-0.5-s0").exists(),
        "killed mid-training, the first run must not be in the results folder"
    );
    run_to_end(b.path(), wb.path());
    for f in [
        "command.txt",
        "curves.png",
        "curves.svg",
        "encoder/encoder.bpk",
    ] {
        assert!(b.path().join(f).exists(), "the results folder has no {f}");
    }
    assert!(
        !b.path().join("runs/rel-0.5-s0/ckpt").exists(),
        "checkpoints must stay in the working folder"
    );

    let read = |d: &Path, f: &str| {
        std::fs::read(d.join(f)).unwrap_or_else(|e| panic!("{}/{f}: {e}", d.display()))
    };
    assert_eq!(
        String::from_utf8(read(a.path(), "report.md")).unwrap(),
        String::from_utf8(read(b.path(), "report.md")).unwrap(),
        "report.md differs"
    );
    for run in ["rel-0.5-s0", "fix-101-s0"] {
        let r = format!("runs/{run}");
        assert!(
            read(a.path(), &format!("{r}/policy.rpol"))
                == read(b.path(), &format!("{r}/policy.rpol")),
            "{run}: policy files differ"
        );
        assert_eq!(
            String::from_utf8(read(a.path(), &format!("{r}/eval.json"))).unwrap(),
            String::from_utf8(read(b.path(), &format!("{r}/eval.json"))).unwrap(),
            "{run}: evaluations differ"
        );
        assert_eq!(
            curve_without_timing(&a.path().join(&r).join("train.csv")),
            curve_without_timing(&b.path().join(&r).join("train.csv")),
            "{run}: training curves differ"
        );
    }

    // The results folder alone is a finished study: run again from it with an empty working
    // folder (a fresh clone), nothing is retrained and the report comes out the same.
    let fresh = tempfile::tempdir().unwrap();
    let before = read(a.path(), "report.md");
    std::fs::remove_file(a.path().join("report.md")).unwrap();
    run_to_end(a.path(), fresh.path());
    assert!(
        !fresh.path().join("runs").exists(),
        "a run already in the results folder was trained again"
    );
    assert_eq!(
        String::from_utf8(before).unwrap(),
        String::from_utf8(read(a.path(), "report.md")).unwrap(),
        "the report rebuilt from the results folder differs"
    );
}
