//! `Policy`: loading errors, the history ring, determinism, reference == fast on every kernel
//! path this CPU has (int8 and int16 activations), the choice of path, and the property that
//! no input or steering state ever yields a masked action.
mod support;

use model_format::{DType, PolicyFile};
use proptest::prelude::*;
use runtime::actions::{ActionConfig, SteerState};
use runtime::{Decision, Error, KernelPath, Kernels, Policy, FRAME_BYTES};
use support::testgraph::{self, Rng};

fn frame(seed: u64) -> Box<[u8; FRAME_BYTES]> {
    let mut rng = Rng(seed);
    let mut f = Box::new([0u8; FRAME_BYTES]);
    for b in f.iter_mut() {
        *b = rng.next_u64() as u8;
    }
    f
}

const SCALARS: [f32; 5] = [0.2, 0.4, -0.1, 0.3, 0.05];

fn run(file: &[u8], frames: &[u64], k: Kernels) -> Vec<Decision> {
    run_at(file, frames, k, None, 0)
}

/// [`run`] with the fast kernels forced onto `path`.
fn run_on(file: &[u8], frames: &[u64], path: KernelPath) -> Vec<Decision> {
    run_at(file, frames, Kernels::Fast, Some(path), 0)
}

/// [`run`] on `path` (else the detected one), in an arena starting `skew` bytes into its
/// buffer.
fn run_at(
    file: &[u8],
    frames: &[u64],
    k: Kernels,
    path: Option<KernelPath>,
    skew: usize,
) -> Vec<Decision> {
    let mut buf = vec![0u8; Policy::arena_bytes(file).unwrap() + skew];
    let mut p = Policy::new(file, &mut buf[skew..]).unwrap();
    p.set_kernels(k);
    if let Some(path) = path {
        p.set_kernel_path(path).unwrap();
        assert_eq!(p.kernel_path(), path);
    }
    frames
        .iter()
        .map(|s| p.step(&frame(*s), &SCALARS))
        .collect()
}

#[test]
fn arena_too_small_is_refused_at_load() {
    let file = testgraph::tiny(ActionConfig::Rel05, 1);
    let need = Policy::arena_bytes(&file).unwrap();
    let mut arena = vec![0u8; need - 1];
    match Policy::new(&file, &mut arena) {
        Err(Error::ArenaTooSmall { needed, available }) => {
            assert_eq!((needed as usize, available), (need, need - 1));
        }
        other => panic!("expected ArenaTooSmall, got {:?}", other.err()),
    }
    // Exactly enough works, and so does more.
    let mut arena = vec![0u8; need + 100];
    assert!(Policy::new(&file, &mut arena).is_ok());
}

#[test]
fn corrupted_files_are_format_errors() {
    let mut file = testgraph::tiny(ActionConfig::F05, 2);
    let n = file.len();
    file[n / 2] ^= 0x40;
    let mut arena = vec![0u8; 1 << 16];
    assert!(matches!(
        Policy::new(&file, &mut arena),
        Err(Error::Format(model_format::FormatError::CrcMismatch { .. }))
    ));
    assert!(matches!(
        Policy::new(&file[..3], &mut arena),
        Err(Error::Format(_))
    ));
}

#[test]
fn unknown_config_and_count_mismatch_are_refused() {
    // Id 9 is no configuration; Rel-0.5's id with F-0.5's 22 actions disagrees.
    let bad_id = testgraph::tiny_custom(9, 5, 3);
    let mut arena = vec![0u8; 1 << 16];
    assert_eq!(
        Policy::new(&bad_id, &mut arena).err(),
        Some(Error::UnknownActionConfig { id: 9 })
    );
    let mismatch = testgraph::tiny_custom(ActionConfig::Rel05.id(), 11, 3);
    assert_eq!(
        Policy::new(&mismatch, &mut arena).err(),
        Some(Error::ActionCountMismatch {
            config: "rel-0.5",
            file: 22,
            expected: 10
        })
    );
}

#[test]
fn history_fills_on_first_step_then_shifts() {
    let file = testgraph::tiny(ActionConfig::Dyn05, 4);
    let pf = PolicyFile::parse(&file).unwrap();
    let (lat, hist) = (pf.header.io.latent, pf.header.io.history);
    let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
    let mut p = Policy::new(&file, &mut arena).unwrap();
    let mut latents = vec![];
    for s in 0..6u64 {
        p.step(&frame(100 + s), &SCALARS);
        let l = p.tensor_bytes(lat).unwrap().to_vec();
        let h = p.tensor_bytes(hist).unwrap().to_vec();
        latents.push(l.clone());
        let d = l.len();
        // Row r (oldest first) holds the latent of step max(0, s - 3 + r).
        for r in 0..4 {
            let src = (s as i64 - 3 + r as i64).max(0) as usize;
            assert_eq!(
                &h[r * d..(r + 1) * d],
                &latents[src][..],
                "step {s} row {r}"
            );
        }
    }
    // Different frames give different latents (else the checks above prove little).
    assert_ne!(latents[0], latents[1]);
    // reset(): the next frame fills every row again.
    p.reset();
    p.step(&frame(7), &SCALARS);
    let l = p.tensor_bytes(lat).unwrap().to_vec();
    let h = p.tensor_bytes(hist).unwrap();
    assert!(h.chunks(l.len()).all(|row| row == &l[..]));
}

#[test]
fn decisions_depend_only_on_the_last_four_frames_and_state() {
    let file = testgraph::tiny(ActionConfig::F05, 5);
    // After 5 steps the history is [B, C, D, E] whatever came first.
    let a = run(&file, &[1, 2, 3, 4, 5], Kernels::Fast);
    let b = run(&file, &[9, 2, 3, 4, 5], Kernels::Fast);
    assert_eq!(a[4], b[4]); // F-0.5 has no mask state: whole decisions agree
    assert_ne!(a[0].logits(), b[0].logits());
}

/// A test-graph builder: configuration and seed to file bytes.
type Builder = fn(ActionConfig, u64) -> Vec<u8>;

/// For int8 and int16 test graphs of every configuration: the reference kernels and the fast
/// ones on every path decide alike, runs repeat, and an arena at an odd address changes
/// nothing.
#[test]
fn reference_and_fast_kernels_agree_and_runs_are_deterministic() {
    let graphs: [(&str, Builder); 2] = [("int8", testgraph::tiny), ("int16", testgraph::tiny_i16)];
    for (kind, graph) in graphs {
        for (i, c) in ActionConfig::ALL.into_iter().enumerate() {
            let file = graph(c, 10 + i as u64);
            let frames: Vec<u64> = (0..6).map(|s| 1000 * i as u64 + s).collect();
            let fast = run(&file, &frames, Kernels::Fast);
            let what = format!("{kind} {}", c.label());
            assert_eq!(fast, run(&file, &frames, Kernels::Reference), "{what}");
            assert_eq!(fast, run(&file, &frames, Kernels::Fast), "{what}");
            assert_eq!(
                fast,
                run_at(&file, &frames, Kernels::Fast, None, 1),
                "{what}"
            );
            for f in support::kernel_paths() {
                let path = f.path();
                assert_eq!(fast, run_on(&file, &frames, path), "{what} on {path}");
            }
            // The logits are not all equal (a degenerate graph would hide argmax bugs).
            assert!(
                fast.iter()
                    .any(|d| d.logits().iter().any(|l| *l != d.logits()[0])),
                "{what}"
            );
        }
    }
}

#[test]
fn argmax_takes_the_best_valid_action() {
    let file = testgraph::tiny(ActionConfig::Rel05, 6);
    for d in run(&file, &[1, 2, 3, 4, 5, 6, 7, 8], Kernels::Fast) {
        let best = (0..d.logits().len())
            .filter(|a| d.mask.valid[*a])
            .max_by_key(|a| (d.logits()[*a], std::cmp::Reverse(*a)))
            .unwrap();
        assert_eq!(d.action as usize, best);
        assert_eq!(d.steer, d.steer_tenths as f32 / 10.0);
        assert_eq!(d.throttle, d.throttle_milli as f32 / 1000.0);
    }
}

#[test]
fn scalars_change_the_decision_inputs() {
    let file = testgraph::tiny(ActionConfig::F10, 8);
    let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
    let mut p = Policy::new(&file, &mut arena).unwrap();
    let f = frame(1);
    let a = p.step(&f, &[0.0; 5]);
    p.reset();
    let b = p.step(&f, &[1.0, -1.0, 0.5, 0.9, 0.1]);
    assert_ne!(a.logits(), b.logits());
}

fn scalar() -> impl Strategy<Value = f32> {
    prop_oneof![
        -2.0f32..2.0,
        Just(f32::NAN),
        Just(f32::INFINITY),
        Just(f32::NEG_INFINITY),
        Just(1e30f32),
        Just(-1e30f32),
        any::<f32>(),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn never_a_masked_action(
        cfg in 0u8..9,
        seed in any::<u64>(),
        steps in prop::collection::vec((any::<u64>(), prop::array::uniform5(scalar()), -12i8..=12, any::<bool>()), 1..6),
    ) {
        let c = ActionConfig::from_id(cfg).unwrap();
        let file = testgraph::tiny(c, seed % 4);
        let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
        let mut p = Policy::new(&file, &mut arena).unwrap();
        let (lo, hi) = c.steer_range();
        for (fs, sc, steer, jump) in steps {
            if jump {
                p.set_steer_state(SteerState { steer_tenths: steer });
            }
            let before = p.steer_state();
            let d = p.step(&frame(fs), &sc);
            prop_assert!(d.mask.valid[d.action as usize], "masked action {} chosen", d.action);
            prop_assert_eq!(d.mask, c.mask(before));
            prop_assert!(lo <= d.steer_tenths && d.steer_tenths <= hi);
            prop_assert_eq!(p.steer_state().steer_tenths, d.steer_tenths);
        }
    }
}

#[test]
fn int16_graphs_have_int16_activations_and_one_byte_of_alignment_slack() {
    let file = testgraph::tiny_i16(ActionConfig::Rel05, 3);
    let pf = PolicyFile::parse(&file).unwrap();
    let io = pf.header.io;
    for id in [io.latent, io.history, io.scalars] {
        assert_eq!(pf.tensors()[id as usize].dtype, DType::I16);
    }
    let prepared = Policy::prepared_bytes(&file).unwrap();
    assert_eq!(
        Policy::arena_bytes(&file).unwrap(),
        pf.header.arena_bytes as usize + 1 + prepared
    );
    // An int8 file needs no slack for its activations.
    let f8 = testgraph::tiny(ActionConfig::Rel05, 3);
    let h8 = PolicyFile::parse(&f8).unwrap().header;
    let prepared8 = Policy::prepared_bytes(&f8).unwrap();
    assert_eq!(
        Policy::arena_bytes(&f8).unwrap(),
        h8.arena_bytes as usize + prepared8
    );
    // Weights are prepared on x86_64 only (its SIMD kernels' layout), one byte of slack
    // included; the Cortex-M4 reads the file's.
    for p in [prepared, prepared8] {
        assert_eq!(p > 0, cfg!(target_arch = "x86_64"), "{p} prepared bytes");
        assert!(
            p == 0 || p % 2 == 1,
            "{p}: even entries and one byte of slack"
        );
    }
}

#[test]
fn paper_sized_int16_graph_reference_equals_fast() {
    let file = testgraph::paper_like_i16(ActionConfig::Rel05, 5);
    let frames = [1u64, 2, 3];
    let reference = run(&file, &frames, Kernels::Reference);
    for f in support::kernel_paths() {
        let path = f.path();
        assert_eq!(run_on(&file, &frames, path), reference, "on {path}");
    }
}

/// A policy runs the detected path; forcing one this CPU has switches to it, one it lacks is
/// refused with the paths named and changes nothing.
#[test]
fn kernel_path_is_detected_and_only_available_paths_can_be_forced() {
    let file = testgraph::tiny(ActionConfig::Rel05, 2);
    let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
    let mut p = Policy::new(&file, &mut arena).unwrap();
    let detected = p.kernel_path();
    assert_eq!(detected, KernelPath::detect());
    assert!(detected.is_available());
    #[cfg(target_arch = "x86_64")]
    {
        let avx2 = std::is_x86_feature_detected!("avx2");
        let avx512 = avx2
            && std::is_x86_feature_detected!("avx512f")
            && std::is_x86_feature_detected!("avx512bw")
            && std::is_x86_feature_detected!("avx512vnni");
        assert_eq!(KernelPath::Avx2.is_available(), avx2);
        assert_eq!(KernelPath::Avx512Vnni.is_available(), avx512);
        let best = match (avx512, avx2) {
            (true, _) => KernelPath::Avx512Vnni,
            (false, true) => KernelPath::Avx2,
            (false, false) => KernelPath::Sse2,
        };
        assert_eq!(detected, best);
        assert!(KernelPath::Portable.is_available() && KernelPath::Sse2.is_available());
    }
    for path in KernelPath::ALL {
        let before = p.kernel_path();
        match p.set_kernel_path(path) {
            Ok(()) => {
                assert!(path.is_available(), "{path}");
                assert_eq!(p.kernel_path(), path);
            }
            Err(e) => {
                assert!(!path.is_available(), "{path}");
                assert_eq!(
                    e,
                    Error::KernelPathUnavailable {
                        requested: path,
                        running: before
                    }
                );
                assert_eq!(p.kernel_path(), before);
            }
        }
    }
    let names: Vec<&str> = KernelPath::ALL.iter().map(|p| p.name()).collect();
    assert_eq!(
        names,
        ["portable", "sse2", "avx2", "avx512-vnni", "arm-dsp"]
    );
}

#[test]
fn int16_scalars_are_quantized_to_int16_codes() {
    let file = testgraph::tiny_i16(ActionConfig::F05, 4);
    let pf = PolicyFile::parse(&file).unwrap();
    let sc = pf.tensors()[pf.header.io.scalars as usize];
    let order = pf.header.observation.scalar_order;
    let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
    let mut p = Policy::new(&file, &mut arena).unwrap();
    let scalars = [0.2, -0.4, f32::INFINITY, f32::NAN, 0.05];
    p.step(&frame(1), &scalars);
    let bytes = p.tensor_bytes(pf.header.io.scalars).unwrap();
    for (k, &kind) in order.iter().enumerate() {
        let got = i16::from_le_bytes([bytes[2 * k], bytes[2 * k + 1]]);
        let x = scalars[kind as usize];
        let want = if x.is_nan() {
            0
        } else {
            (x / sc.scale).round().clamp(-32768.0, 32767.0) as i16
        };
        assert_eq!(got, want, "scalar {kind} = {x}");
    }
}
