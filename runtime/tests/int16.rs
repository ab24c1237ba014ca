//! int16 activations (the 16x8 scheme) through `Policy`: reference == fast on whole test
//! graphs, an arena of any alignment, the int16 scalars, and the interpolated lookup table.
mod support;

use model_format::{DType, PolicyFile};
use runtime::actions::ActionConfig;
use runtime::kernels::reference;
use runtime::{Decision, Kernels, Policy, FRAME_BYTES};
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

/// Steps `file` on `frames` in an arena starting `skew` bytes into a buffer.
fn run(file: &[u8], frames: &[u64], k: Kernels, skew: usize) -> Vec<Decision> {
    let mut buf = vec![0u8; Policy::arena_bytes(file).unwrap() + skew];
    let mut p = Policy::new(file, &mut buf[skew..]).unwrap();
    p.set_kernels(k);
    frames
        .iter()
        .map(|s| p.step(&frame(*s), &SCALARS))
        .collect()
}

#[test]
fn int16_graphs_have_int16_activations_and_one_byte_of_alignment_slack() {
    let file = testgraph::tiny_i16(ActionConfig::Rel05, 3);
    let pf = PolicyFile::parse(&file).unwrap();
    let io = pf.header.io;
    for id in [io.latent, io.history, io.scalars] {
        assert_eq!(pf.tensors()[id as usize].dtype, DType::I16);
    }
    assert_eq!(
        Policy::arena_bytes(&file).unwrap(),
        pf.header.arena_bytes as usize + 1
    );
    // An int8 file needs no slack.
    let f8 = testgraph::tiny(ActionConfig::Rel05, 3);
    let h8 = PolicyFile::parse(&f8).unwrap().header;
    assert_eq!(Policy::arena_bytes(&f8).unwrap(), h8.arena_bytes as usize);
}

#[test]
fn int16_reference_and_fast_agree_at_any_arena_alignment() {
    for (i, c) in ActionConfig::ALL.into_iter().enumerate() {
        let file = testgraph::tiny_i16(c, 20 + i as u64);
        let frames: Vec<u64> = (0..6).map(|s| 77 * i as u64 + s).collect();
        let fast = run(&file, &frames, Kernels::Fast, 0);
        assert_eq!(
            fast,
            run(&file, &frames, Kernels::Reference, 0),
            "{}",
            c.label()
        );
        // An odd start: the policy skips a byte, and nothing changes.
        assert_eq!(fast, run(&file, &frames, Kernels::Fast, 1), "{}", c.label());
        assert!(
            fast.iter()
                .any(|d| d.logits().iter().any(|l| *l != d.logits()[0])),
            "{}: degenerate logits",
            c.label()
        );
    }
}

#[test]
fn paper_sized_int16_graph_reference_equals_fast() {
    let file = testgraph::paper_like_i16(ActionConfig::Rel05, 5);
    let frames = [1u64, 2, 3];
    assert_eq!(
        run(&file, &frames, Kernels::Fast, 0),
        run(&file, &frames, Kernels::Reference, 0)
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

/// The int16 table: exact at the samples, linear between them, clamped.
#[test]
fn int16_lookup_interpolates_between_samples() {
    // t[k] = 100 k - 25600: a straight line, so every input maps to x * 100 / 128 + ... .
    let table: Vec<u8> = (0..513i32)
        .flat_map(|k| ((100 * k - 25600).clamp(-32768, 32767) as i16).to_le_bytes())
        .collect();
    let x: Vec<i16> = vec![-32768, -32767, -32704, 0, 64, 127, 128, 32767];
    let mut out = vec![0i16; x.len()];
    reference::lut16(&table, &x, &mut out);
    for (&xi, &o) in x.iter().zip(&out) {
        let u = xi as i32 + 32768;
        let (k, f) = (u >> 7, u & 127);
        let want = (100 * k - 25600) + ((100 * f + 64) >> 7);
        assert_eq!(o as i32, want, "x = {xi}");
    }
    assert_eq!(out[0], -25600); // sample 0 exactly
    assert_eq!(out[3], 0); // x = 0 is sample 256
}
