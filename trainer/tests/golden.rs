//! Golden policy files in `fixtures/golden/`, each with its description `.txt`:
//!
//! - `tiny-rel-0.5`: seeded random weights of the tiny network, calibrated on seeded synthetic
//!   frames (`trainer::golden`), int16 activations (the default). No training, no simulator:
//!   it isolates the export arithmetic. `tiny-rel-0.5-int8`: the same with int8 activations.
//! - `fixtures/embedded/paper-rel-0.5` (and `-int8`): the paper preset with seeded random
//!   weights, exported like the golden files; the embedded check measures them.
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
    check_fixture("golden", name, bytes)
}

/// [`check_golden`] for `fixtures/{folder}/{name}.*`.
fn check_fixture(folder: &str, name: &str, bytes: &[u8]) {
    let dir = fixtures().join(folder);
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
fn int8_golden_policy_file_is_rebuilt_bit_for_bit() {
    let bytes = trainer::golden::golden_policy_int8().expect("int8 golden export");
    let f = model_format::PolicyFile::parse(&bytes).unwrap();
    assert!(f
        .tensors()
        .iter()
        .all(|t| t.dtype != model_format::DType::I16));
    check_golden(trainer::golden::GOLDEN_INT8_NAME, &bytes);
}

#[test]
fn stored_checkpoint_exports_bit_for_bit() {
    let run = fixtures().join("runs/tiny-rel-0.5");
    let opts = ExportOptions {
        calib_steps: 1000,
        holdout_steps: 300,
        max_episode_steps: 200,
        revision: "golden".into(),
        ..ExportOptions::default()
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
        "float-vs-integer agreement {:.4} < 0.99",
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

/// The largest `|code|` int16 tensor `t` can hold: its producer's clamp or table (the
/// history holds the latent's codes); the whole type where nothing bounds it.
fn max_code(f: &model_format::PolicyFile, t: u16) -> i64 {
    use model_format::Op;
    let io = f.header.io;
    let t = if t == io.history { io.latent } else { t };
    for op in f.ops() {
        if model_format::op_io(op).output != t {
            continue;
        }
        return match op {
            Op::Conv2d { act, .. }
            | Op::DepthwiseConv2d { act, .. }
            | Op::FullyConnected { act, .. }
            | Op::Conv1d { act, .. }
            | Op::Add { act, .. } => (act.min as i64).abs().max((act.max as i64).abs()),
            Op::Lut { table, .. } => table
                .chunks_exact(2)
                .map(|b| (i16::from_le_bytes([b[0], b[1]]) as i64).abs())
                .max()
                .unwrap_or(32768),
            _ => 32768,
        };
    }
    32768
}

/// Every weighted op reading an int16 tensor: `|bias| + max|code| * Σ|w| < 2^31` for every
/// channel (the runtime's i32 accumulators cannot wrap); returns how many inputs the exporter
/// had to give fewer codes (a clamp below 32767) for it.
fn assert_no_accumulator_overflow(f: &model_format::PolicyFile) -> usize {
    use model_format::{DType, Op};
    let mut narrowed = 0;
    for op in f.ops() {
        let (input, params, depthwise) = match op {
            Op::Conv2d { input, params, .. }
            | Op::FullyConnected { input, params, .. }
            | Op::Conv1d { input, params, .. } => (*input, params, false),
            Op::DepthwiseConv2d { input, params, .. } => (*input, params, true),
            _ => continue,
        };
        if f.tensors()[input as usize].dtype != DType::I16 {
            continue;
        }
        let bound = max_code(f, input);
        narrowed += (bound < 32767) as usize;
        let c = params.requant.bias.len() / 4;
        let per = params.weights.len() / c;
        for ch in 0..c {
            let w = |i: usize| {
                let at = if depthwise { i * c + ch } else { ch * per + i };
                (params.weights[at] as i8 as i64).abs()
            };
            let sum: i64 = (0..per).map(w).sum();
            let bias = model_format::le_i32(params.requant.bias, ch) as i64;
            let acc = bias.abs() + bound * sum;
            assert!(
                acc < 1 << 31,
                "{}: channel {ch} could reach {acc}",
                model_format::op_name(op)
            );
        }
    }
    narrowed
}

/// The paper-preset files the embedded check measures (`fixtures/embedded/paper-rel-0.5*.rpol`)
/// are what the exporter writes today, and meet the size and arena targets.
#[test]
fn paper_preset_file_meets_size_and_arena_targets() {
    use trainer::golden::{paper_policy, PAPER_INT8_NAME, PAPER_NAME};
    let bytes = paper_policy(model_format::DType::I16).unwrap();
    check_fixture("embedded", PAPER_NAME, &bytes);
    let int8 = paper_policy(model_format::DType::I8).unwrap();
    check_fixture("embedded", PAPER_INT8_NAME, &int8);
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
    // What the device's 64 KiB arena must hold: the activations, the carried Conv1d rows
    // and the alignment byte (nothing is prepared off x86_64).
    let device = runtime::Policy::arena_bytes(&bytes).unwrap()
        - runtime::Policy::prepared_bytes(&bytes).unwrap();
    assert!(
        device <= 65_536,
        "arena {device} bytes > 64 KiB (the file's activations {})",
        f.header.arena_bytes
    );
    // int16 activations by default; the paper's 1,280-input latent layer would overflow at
    // the full int16 range with these weights, so its input must have been narrowed.
    assert_eq!(
        f.tensors()[f.header.io.latent as usize].dtype,
        model_format::DType::I16
    );
    assert!(assert_no_accumulator_overflow(&f) > 0);
}

#[test]
fn golden_int16_files_cannot_overflow_an_accumulator() {
    for bytes in [
        trainer::golden::golden_policy().unwrap(),
        std::fs::read(fixtures().join("golden/trained-tiny-rel-0.5.rpol")).unwrap(),
    ] {
        let f = model_format::PolicyFile::parse(&bytes).unwrap();
        assert_no_accumulator_overflow(&f);
    }
}
