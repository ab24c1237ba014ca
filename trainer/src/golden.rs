//! The golden policy file: the tiny network with seeded random weights, calibrated on seeded
//! synthetic frames, exported for Rel-0.5. No training and no simulator: it depends only on
//! the export path, so any change to the file format or to quantization shows up in it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use runtime::actions::ActionConfig;

use crate::arch::ArchSpec;
use crate::export::float_net::FloatNet;
use crate::export::{
    export_policy_with, CalibEpisode, ExportError, ProvenanceInfo, QuantOptions, FRAME_BYTES,
};
use model_format::DType;

/// File name of the golden policy in `fixtures/golden/` (int16 activations, the default).
pub const GOLDEN_NAME: &str = "tiny-rel-0.5";
/// The same network exported with int8 activations.
pub const GOLDEN_INT8_NAME: &str = "tiny-rel-0.5-int8";
/// Weight seed of the golden network.
pub const GOLDEN_SEED: u64 = 20260101;
/// File name of the paper-preset policy in `fixtures/embedded/` (random weights, int16
/// activations): what `reins export --preset paper` writes, measured by the embedded check.
pub const PAPER_NAME: &str = "paper-rel-0.5";
/// The same network exported with int8 activations.
pub const PAPER_INT8_NAME: &str = "paper-rel-0.5-int8";
/// Weight seed of the paper-preset fixture.
pub const PAPER_SEED: u64 = 1;

/// Seeded synthetic episodes: blocky frames (road-like bands that drift) and scalars in range.
pub fn synthetic_episodes(seed: u64, episodes: usize, steps: usize) -> Vec<CalibEpisode> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..episodes)
        .map(|_| {
            let mut shift: i32 = rng.gen_range(-8..8);
            let width: i32 = rng.gen_range(12..28);
            let steps = (0..steps)
                .map(|_| {
                    shift += rng.gen_range(-1..=1);
                    let mut f = Box::new([0u8; FRAME_BYTES]);
                    for y in 0..64i32 {
                        for x in 0..64i32 {
                            let d = (x - 32 - shift - (y - 32) / 8).abs();
                            let px = ((y * 64 + x) * 3) as usize;
                            let rgb = if d < width / 2 {
                                [80, 80, 80]
                            } else {
                                [20, 90, 20]
                            };
                            f[px..px + 3].copy_from_slice(&rgb);
                            if d == width / 2 {
                                f[px..px + 3].copy_from_slice(&[240, 240, 240]);
                            }
                        }
                    }
                    let s = [
                        rng.gen_range(0.0..=1.0),
                        rng.gen_range(0.0..=1.0),
                        rng.gen_range(-1.0..=1.0),
                        rng.gen_range(0.0..=1.0),
                        rng.gen_range(0.0..=1.0),
                    ];
                    (f, s)
                })
                .collect();
            CalibEpisode { steps }
        })
        .collect()
}

/// Builds the golden policy file bytes.
pub fn golden_policy() -> Result<Vec<u8>, ExportError> {
    policy_for(&ArchSpec::tiny(), ActionConfig::Rel05, GOLDEN_SEED)
}

/// Builds the int8-activation golden policy file bytes.
pub fn golden_policy_int8() -> Result<Vec<u8>, ExportError> {
    policy_for_with(
        &ArchSpec::tiny(),
        ActionConfig::Rel05,
        GOLDEN_SEED,
        DType::I8,
    )
}

/// The paper-preset fixture's bytes with `activations` (int16: [`PAPER_NAME`], int8:
/// [`PAPER_INT8_NAME`]).
pub fn paper_policy(activations: DType) -> Result<Vec<u8>, ExportError> {
    policy_for_with(
        &ArchSpec::paper(),
        ActionConfig::Rel05,
        PAPER_SEED,
        activations,
    )
}

/// A random-weight policy of any preset and configuration (the golden file, benches), with
/// the default activations.
pub fn policy_for(
    arch: &ArchSpec,
    config: ActionConfig,
    seed: u64,
) -> Result<Vec<u8>, ExportError> {
    policy_for_with(arch, config, seed, QuantOptions::default().activations)
}

/// [`policy_for`] with `activations` (int8 or int16).
pub fn policy_for_with(
    arch: &ArchSpec,
    config: ActionConfig,
    seed: u64,
    activations: DType,
) -> Result<Vec<u8>, ExportError> {
    let net = FloatNet::random(arch, seed).with_actions(config.action_count());
    let episodes = synthetic_episodes(seed ^ 0x5eed, 4, 16);
    let info = ProvenanceInfo {
        steps: 0,
        seed,
        source_revision: "golden".into(),
        note: "random weights, synthetic calibration".into(),
        standstill_throttle: false,
    };
    let q = QuantOptions {
        activations,
        ..QuantOptions::default()
    };
    export_policy_with(&net, config, &episodes, &info, q)
}
