//! Run directories and checkpoints, written atomically.
//!
//! ```text
//! DIR/run.json          what the run is (arch, config, PPO settings, seed, threads, steps)
//! DIR/encoder.bpk       the frozen encoder (burnpack)
//! DIR/ckpt/LATEST       the name of the newest complete checkpoint
//! DIR/ckpt/u000010/     head.bpk, optim.bpk, state.json (RNGs, environments, stats, log rows)
//! DIR/train.csv, DIR/reward.png
//! ```
//! A checkpoint folder is filled under a temporary name and renamed, then LATEST is replaced
//! (temp + rename): a run killed at any moment leaves LATEST naming a complete checkpoint.

use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: expected {expected}, found {found}")]
    Corrupt {
        path: PathBuf,
        expected: String,
        found: String,
    },
    #[error(
        "{path}: not a run directory (no {missing}); expected the --out folder of `reins train`"
    )]
    NotARun { path: PathBuf, missing: String },
}

pub fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    std::fs::write(&tmp, bytes)?;
    std::fs::rename(&tmp, path)
}

pub fn ckpt_root(run: &Path) -> PathBuf {
    run.join("ckpt")
}

/// Creates an empty temporary checkpoint folder for update `update`.
pub fn begin(run: &Path, update: u64) -> Result<PathBuf, CheckpointError> {
    let tmp = ckpt_root(run).join(format!(".tmp-u{update:06}"));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io_err(&tmp))?;
    Ok(tmp)
}

/// Publishes a filled temporary folder as the newest checkpoint and drops older ones.
pub fn commit(run: &Path, tmp: &Path, update: u64) -> Result<PathBuf, CheckpointError> {
    let root = ckpt_root(run);
    let name = format!("u{update:06}");
    let dst = root.join(&name);
    if dst.exists() {
        std::fs::remove_dir_all(&dst).map_err(io_err(&dst))?;
    }
    std::fs::rename(tmp, &dst).map_err(io_err(&dst))?;
    let latest = root.join("LATEST");
    write_atomic(&latest, name.as_bytes()).map_err(io_err(&latest))?;
    for e in std::fs::read_dir(&root).map_err(io_err(&root))?.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with('u') && n != name && e.path().is_dir() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
    Ok(dst)
}

/// The newest complete checkpoint of a run.
pub fn latest(run: &Path) -> Result<PathBuf, CheckpointError> {
    let latest = ckpt_root(run).join("LATEST");
    if !latest.exists() {
        return Err(CheckpointError::NotARun {
            path: run.to_path_buf(),
            missing: "ckpt/LATEST".into(),
        });
    }
    let name = std::fs::read_to_string(&latest).map_err(io_err(&latest))?;
    let name = name.trim();
    if !(name.starts_with('u') && name.len() == 7 && name[1..].bytes().all(|b| b.is_ascii_digit()))
    {
        return Err(CheckpointError::Corrupt {
            path: latest,
            expected: "a checkpoint name like u000010".into(),
            found: format!("{name:?}"),
        });
    }
    let dir = ckpt_root(run).join(name);
    if !dir.is_dir() {
        return Err(CheckpointError::Corrupt {
            path: latest,
            expected: format!("an existing checkpoint folder {}", dir.display()),
            found: "nothing".into(),
        });
    }
    Ok(dir)
}

/// Reads and parses a JSON file, naming it in every error.
pub fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &str,
) -> Result<T, CheckpointError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    serde_json::from_str(&text).map_err(|e| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        expected: what.to_string(),
        found: format!("invalid JSON ({e})"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// serde_json's default parser is not correctly rounded: without `float_roundtrip` this
    /// logged explained variance came back one bit off and a resumed run's curve differed.
    #[test]
    fn state_json_gives_back_every_f64_bit_for_bit() {
        for v in [
            -0.0009211277938447893f64,
            -0.00045978712538878125,
            f64::from(-0.000_921_127_8f32),
            1.0 / 3.0,
        ] {
            let text = serde_json::to_string(&v).unwrap();
            let back: f64 = serde_json::from_str(&text).unwrap();
            assert_eq!(back.to_bits(), v.to_bits(), "{v:e} -> {text} -> {back:e}");
        }
    }

    #[test]
    fn latest_names_the_committed_checkpoint_and_rejects_garbage() {
        let d = tempfile::tempdir().unwrap();
        assert!(matches!(
            latest(d.path()),
            Err(CheckpointError::NotARun { .. })
        ));
        let t = begin(d.path(), 3).unwrap();
        std::fs::write(t.join("x"), b"1").unwrap();
        let c = commit(d.path(), &t, 3).unwrap();
        assert_eq!(latest(d.path()).unwrap(), c);
        let t = begin(d.path(), 4).unwrap();
        commit(d.path(), &t, 4).unwrap();
        assert!(!c.exists(), "older checkpoints are dropped");
        std::fs::write(ckpt_root(d.path()).join("LATEST"), b"../etc").unwrap();
        let e = latest(d.path()).unwrap_err().to_string();
        assert!(e.contains("LATEST") && e.contains("../etc"), "{e}");
    }
}
