//! `reins curves`: overlays runs' train.csv columns in one PNG, and says which file lacks a
//! column instead of drawing an empty picture.

use std::process::Command;

const CSV: &str = "update,steps,mean_reward,success_rate\n1,2048,10.0,0.1\n2,4096,20.0,0.3\n";

#[test]
fn curves_overlays_two_runs_and_names_a_missing_column() {
    let d = tempfile::tempdir().unwrap();
    for run in ["a", "b"] {
        std::fs::create_dir_all(d.path().join(run)).unwrap();
        std::fs::write(d.path().join(run).join("train.csv"), CSV).unwrap();
    }
    let png = d.path().join("cmp.png");
    let o = Command::new(env!("CARGO_BIN_EXE_reins"))
        .arg("curves")
        .arg(d.path().join("a"))
        .arg(d.path().join("b").join("train.csv"))
        .args([
            "--label",
            "burn",
            "--label",
            "fast",
            "--column",
            "success_rate",
            "--out",
        ])
        .arg(&png)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));

    let o = Command::new(env!("CARGO_BIN_EXE_reins"))
        .arg("curves")
        .arg(d.path().join("a"))
        .args(["--column", "lane_dev", "--out"])
        .arg(d.path().join("x.png"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("train.csv") && err.contains("no column \"lane_dev\""),
        "{err}"
    );
    assert!(!d.path().join("x.png").exists(), "no picture on error");
}
