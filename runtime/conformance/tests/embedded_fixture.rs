//! The embedded check's inputs (fixtures/embedded/) are exactly what this generator writes,
//! and the host's decisions on them are the committed ones. A failure here after a change to
//! the file format or the kernels means the fixtures are stale: rerun with
//! `REINS_WRITE_FIXTURES=1 cargo test -p runtime-conformance --test embedded_fixture` and review the diff
//! of decisions.txt (a changed decision is a behaviour change, not just a new file).
mod support;

use std::path::PathBuf;

use runtime::actions::ActionConfig;
use runtime::{Policy, FRAME_BYTES, SCALARS};
use support::testgraph::{self, Rng};

const STEPS: usize = 8;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fixtures/embedded")
}

/// A BEV-like frame: a background, a road band that drifts sideways step by step, lane
/// marks, and some noise (the policy sees varied but reproducible pictures).
fn frame(step: usize, rng: &mut Rng) -> Vec<u8> {
    let mut f = vec![0u8; FRAME_BYTES];
    let centre = 32 + (step as i64 * 3) % 17 - 8;
    for y in 0..64i64 {
        for x in 0..64i64 {
            let road = (x - centre - (y - 32) / 4).abs() < 10;
            let mark = road && (x - centre - (y - 32) / 4).abs() == 0 && (y / 4) % 2 == 0;
            let rgb: [u8; 3] = if mark {
                [255, 255, 255]
            } else if road {
                [90, 90, 100]
            } else {
                [30, 120, 40]
            };
            for (c, v) in rgb.iter().enumerate() {
                let noise = rng.range(-12, 12);
                f[((y * 64 + x) * 3) as usize + c] = (*v as i64 + noise).clamp(0, 255) as u8;
            }
        }
    }
    f
}

/// Scalars per step, including the awkward ones (NaN, infinities, 1e30).
fn scalars(step: usize) -> [f32; SCALARS] {
    let t = step as f32 / STEPS as f32;
    match step {
        5 => [f32::NAN, 0.5, f32::INFINITY, 0.1, 0.0],
        6 => [0.2, 1e30, -0.1, f32::NEG_INFINITY, 0.3],
        _ => [0.2 * t, t, 0.1 - 0.2 * t, 0.3 * t, 0.05],
    }
}

fn inputs() -> Vec<u8> {
    let mut rng = Rng(0xE1BE_DDED);
    let mut out = vec![];
    for s in 0..STEPS {
        out.extend(frame(s, &mut rng));
        for v in scalars(s) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

fn decisions(file: &[u8], inputs: &[u8]) -> String {
    let mut arena = vec![0u8; Policy::arena_bytes(file).unwrap()];
    let mut p = Policy::new(file, &mut arena).unwrap();
    let mut text = String::new();
    for (i, rec) in inputs.chunks_exact(FRAME_BYTES + 4 * SCALARS).enumerate() {
        let frame: &[u8; FRAME_BYTES] = rec[..FRAME_BYTES].try_into().unwrap();
        let mut sc = [0f32; SCALARS];
        for (k, b) in rec[FRAME_BYTES..].chunks_exact(4).enumerate() {
            sc[k] = f32::from_le_bytes(b.try_into().unwrap());
        }
        text += &format!("step {i} {}\n", p.step(frame, &sc));
    }
    text
}

#[test]
fn fixtures_are_what_the_generator_writes() {
    let policy = testgraph::tiny(ActionConfig::Rel05, 42);
    let inputs = inputs();
    let expected = decisions(&policy, &inputs);
    let files = [
        ("testgraph-rel-0.5.rpol", policy.clone()),
        ("inputs.bin", inputs.clone()),
        ("decisions.txt", expected.clone().into_bytes()),
    ];
    if std::env::var_os("REINS_WRITE_FIXTURES").is_some() {
        std::fs::create_dir_all(dir()).unwrap();
        for (name, bytes) in &files {
            std::fs::write(dir().join(name), bytes).unwrap();
        }
    }
    for (name, bytes) in &files {
        let path = dir().join(name);
        let found = std::fs::read(&path)
            .unwrap_or_else(|e| panic!("{}: {e} (see this file's docs)", path.display()));
        assert!(
            found == *bytes,
            "{} differs from the generator's output (see this file's docs)",
            path.display()
        );
    }
    // The sequence is not degenerate: more than one action is chosen.
    let actions: std::collections::BTreeSet<&str> = expected
        .lines()
        .map(|l| l.split(' ').nth(2).unwrap())
        .collect();
    assert!(
        actions.len() > 1,
        "every step chose the same action:\n{expected}"
    );
}
