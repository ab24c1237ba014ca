//! Golden policy files in `fixtures/golden/`, each with its description `.txt`:
//!
//! - `tiny-rel-0.5`: seeded random weights of the tiny network, calibrated on seeded synthetic
//!   frames (`trainer::golden`). No training, no simulator: it isolates the export arithmetic.
//! - `trained-tiny-rel-0.5`: the checkpoint stored in `fixtures/runs/tiny-rel-0.5/` (a short
//!   `reins train --preset tiny` run), exported through `reins export`'s own path: calibration
//!   on deterministic simulator rollouts of the float policy, then quantization.
//!
//! A failure means the file format, the quantization arithmetic, the calibration rollouts (the
//! simulator or the float reference) or the export path changed. If that was intended, bump
//! `model_format::FORMAT_VERSION` when the wire layout changed, then regenerate with
//! `REINS_REGENERATE=1 cargo test -p trainer --test golden` and commit the files. Nothing in
//! either export depends on SIMD features or thread count (weights are only loaded through
//! burn; every computation after that is sequential scalar code), so the files are identical
//! on any machine.

use std::path::PathBuf;

use trainer::export::from_run::{export_run, ExportOptions};

fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures")
}

/// Compares `bytes` (and its description) with `fixtures/golden/{name}.*`, or rewrites them
/// under `REINS_REGENERATE`.
fn check_golden(name: &str, bytes: &[u8]) {
    let dir = fixtures().join("golden");
    let text = trainer::inspect::describe(bytes).expect("golden describes");
    let (bin, txt) = (
        dir.join(format!("{name}.rpol")),
        dir.join(format!("{name}.txt")),
    );
    if std::env::var_os("REINS_REGENERATE").is_some() {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(&bin, bytes).unwrap();
        std::fs::write(&txt, &text).unwrap();
        eprintln!("regenerated {} and {}", bin.display(), txt.display());
    }
    let stored = std::fs::read(&bin).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (regenerate: REINS_REGENERATE=1 cargo test -p trainer --test golden)",
            bin.display()
        )
    });
    assert_eq!(
        stored.len(),
        bytes.len(),
        "{name}: golden file size changed"
    );
    assert!(
        stored == bytes,
        "{name}: golden policy file differs (crc {:#010x} stored vs {:#010x} built)",
        model_format::crc32(&stored),
        model_format::crc32(bytes)
    );
    let stored_text = std::fs::read_to_string(&txt).unwrap();
    assert_eq!(stored_text, text, "{name}: golden description differs");
}

#[test]
fn golden_policy_file_is_rebuilt_bit_for_bit() {
    let bytes = trainer::golden::golden_policy().expect("golden export");
    check_golden(trainer::golden::GOLDEN_NAME, &bytes);
}

#[test]
fn stored_checkpoint_exports_bit_for_bit() {
    let run = fixtures().join("runs/tiny-rel-0.5");
    let opts = ExportOptions {
        calib_steps: 1000,
        holdout_steps: 300,
        max_episode_steps: 200,
        revision: "golden".into(),
    };
    let r = export_run(&run, &opts).unwrap_or_else(|e| panic!("{}: {e}", run.display()));
    assert!(r.calib_observations >= 1000);
    eprintln!(
        "trained-tiny-rel-0.5: agreement {:.2}% on {} steps, mean logit error {:.4}",
        r.check.agreement * 100.0,
        r.check.holdout_observations,
        r.check.mean_logit_error
    );
    assert!(
        r.check.agreement >= 0.99,
        "float-vs-int8 agreement {:.4} < 0.99",
        r.check.agreement
    );
    check_golden("trained-tiny-rel-0.5", &r.bytes);
}

#[test]
fn golden_file_uses_every_op_kind_and_the_papers_observation() {
    let bytes = trainer::golden::golden_policy().unwrap();
    let f = model_format::PolicyFile::parse(&bytes).unwrap();
    let mut kinds: Vec<&str> = f.ops().map(model_format::op_name).collect();
    kinds.sort();
    kinds.dedup();
    assert_eq!(
        kinds,
        [
            "Add",
            "AvgPool",
            "Concat",
            "Conv1d",
            "Conv2d",
            "DepthwiseConv2d",
            "FullyConnected",
            "Lut",
            "Pointwise"
        ]
    );
    let o = f.header.observation;
    assert_eq!(
        (
            o.frame_height,
            o.frame_width,
            o.frame_channels,
            o.stack,
            o.scalar_count
        ),
        (64, 64, 3, 4, 5)
    );
    assert_eq!(f.header.provenance.label, "rel-0.5");
}

#[test]
fn paper_preset_file_meets_size_and_arena_targets() {
    use runtime::actions::ActionConfig;
    let bytes =
        trainer::golden::policy_for(&trainer::arch::ArchSpec::paper(), ActionConfig::Rel05, 1)
            .unwrap();
    let f = model_format::PolicyFile::parse(&bytes).unwrap();
    eprintln!(
        "paper preset: {} bytes, arena {} bytes, {} MACs/step",
        bytes.len(),
        f.header.arena_bytes,
        f.header.macs_per_step
    );
    assert!(
        bytes.len() <= 1_258_291,
        "policy file {} bytes > 1.2 MiB",
        bytes.len()
    );
    assert!(
        f.header.arena_bytes <= 65_536,
        "arena {} bytes > 64 KiB",
        f.header.arena_bytes
    );
}
