//! Golden policy file: `fixtures/golden/tiny-rel-0.5.rpol` and its description `.txt`.
//!
//! The test rebuilds the file from seeded random weights and seeded synthetic calibration
//! frames (`trainer::golden`) and compares it byte for byte. A failure means the file format,
//! the quantization arithmetic or the export path changed: if that was intended, bump
//! `model_format::FORMAT_VERSION` when the wire layout changed, then regenerate with
//! `REINS_REGENERATE=1 cargo test -p trainer --test golden` and commit both files.
//! Nothing in the build depends on SIMD features or thread count, so it is identical anywhere.

use std::path::PathBuf;

fn golden_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/golden")
}

#[test]
fn golden_policy_file_is_rebuilt_bit_for_bit() {
    let bytes = trainer::golden::golden_policy().expect("golden export");
    let text = trainer::inspect::describe(&bytes).expect("golden describes");
    let name = trainer::golden::GOLDEN_NAME;
    let (bin, txt) = (
        golden_dir().join(format!("{name}.rpol")),
        golden_dir().join(format!("{name}.txt")),
    );
    if std::env::var_os("REINS_REGENERATE").is_some() {
        std::fs::create_dir_all(golden_dir()).unwrap();
        std::fs::write(&bin, &bytes).unwrap();
        std::fs::write(&txt, &text).unwrap();
        eprintln!("regenerated {} and {}", bin.display(), txt.display());
    }
    let stored = std::fs::read(&bin).unwrap_or_else(|e| {
        panic!(
            "{}: {e} (regenerate: REINS_REGENERATE=1 cargo test -p trainer --test golden)",
            bin.display()
        )
    });
    assert_eq!(stored.len(), bytes.len(), "golden file size changed");
    assert!(
        stored == bytes,
        "golden policy file differs (crc {:#010x} stored vs {:#010x} built)",
        model_format::crc32(&stored),
        model_format::crc32(&bytes)
    );
    let stored_text = std::fs::read_to_string(&txt).unwrap();
    assert_eq!(stored_text, text, "golden description differs");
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
