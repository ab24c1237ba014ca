//! The deploy build of `reins` (`cargo test -p trainer --no-default-features`, which CI runs):
//! without burn it still inspects and runs policy files, and the training commands say which
//! build has them instead of failing as unknown subcommands. In the default build the same
//! file checks that those commands exist.

use std::path::PathBuf;
use std::process::Command;

fn golden() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden/tiny-rel-0.5.rpol")
}

#[test]
fn inspect_works_in_every_build() {
    let o = Command::new(env!("CARGO_BIN_EXE_reins"))
        .arg("inspect")
        .arg(golden())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("crc"));
}

#[cfg(not(feature = "train"))]
#[test]
fn training_commands_name_the_full_build() {
    for cmd in ["pretrain", "train", "export", "study"] {
        let o = Command::new(env!("CARGO_BIN_EXE_reins"))
            .args([cmd, "--help"])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "reins {cmd}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("deploy build") && err.contains("cargo build --release -p trainer"),
            "reins {cmd}: {err}"
        );
    }
}

#[cfg(feature = "train")]
#[test]
fn training_commands_exist_in_the_default_build() {
    for cmd in ["pretrain", "train", "export", "study"] {
        let o = Command::new(env!("CARGO_BIN_EXE_reins"))
            .args([cmd, "--help"])
            .output()
            .unwrap();
        assert!(o.status.success(), "reins {cmd} --help");
    }
}
