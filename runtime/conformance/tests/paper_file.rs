//! The paper preset as the exporter writes it (fixtures/embedded/paper-rel-0.5*.rpol, random
//! weights, 3.58 M MACs a step): what a user deploys. Every kernel path this CPU has, on the
//! weights `Policy::new` prepares for it, decides as the reference kernels do, logits and
//! value included, over a stream of frames (the history fills and shifts), with int16 and
//! with int8 activations; and the prepared weights take the bytes the docs state.
mod support;

use runtime::{Decision, KernelPath, Kernels, Policy, FRAME_BYTES};
use support::testgraph::Rng;

fn fixture(name: &str) -> Vec<u8> {
    let path = format!(
        "{}/../../fixtures/embedded/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e} (fixtures/embedded/ is committed)"))
}

/// `steps` decisions on random frames and scalars, with `k` (on `path` for the fast ones).
fn decisions(file: &[u8], k: Kernels, path: Option<KernelPath>, steps: usize) -> Vec<Decision> {
    let mut arena = vec![0u8; Policy::arena_bytes(file).unwrap()];
    let mut p = Policy::new(file, &mut arena).unwrap();
    p.set_kernels(k);
    if let Some(path) = path {
        p.set_kernel_path(path).unwrap();
    }
    let mut rng = Rng(11);
    (0..steps)
        .map(|_| {
            let mut frame = [0u8; FRAME_BYTES];
            frame.iter_mut().for_each(|b| *b = rng.next_u64() as u8);
            let scalars = [0; 5].map(|_| rng.unit() as f32 * 2.0 - 1.0);
            p.step(&frame, &scalars)
        })
        .collect()
}

#[test]
#[cfg_attr(miri, ignore = "the paper network is minutes a step under Miri")]
fn the_paper_file_decides_the_same_on_every_path() {
    for name in ["paper-rel-0.5.rpol", "paper-rel-0.5-int8.rpol"] {
        let file = fixture(name);
        let reference = decisions(&file, Kernels::Reference, None, 6);
        for f in support::kernel_paths() {
            let path = f.path();
            let fast = decisions(&file, Kernels::Fast, Some(path), 6);
            assert_eq!(fast, reference, "{name} on {path}");
        }
    }
}

#[test]
fn the_paper_file_prepares_the_bytes_the_docs_state() {
    let file = fixture("paper-rel-0.5.rpol");
    let prepared = Policy::prepared_bytes(&file).unwrap();
    // On x86_64: pointwise layers 66,304 entries, the stem 480 (kernel rows padded from 9 to
    // 10), the short Conv1d 32,768 as int16 input pairs (the long one's field of 1,024 has
    // none), depthwise 8,000. With AVX-512 VNNI also every dense layer 16 channels side by
    // side in groups of four inputs (the int8 kernels' layout): both Conv1d layers and every
    // fully connected one with an activation output 455,808 (the 1280 -> 512 layer 328,704:
    // 32 blocks of 16 sums and 320 groups x 64 bytes), the stem and the pointwise layers
    // 35,648; and the depthwise layers in their own tap pairs after their sums 9,600. 2 bytes
    // each and one of slack.
    let expected = match (
        cfg!(target_arch = "x86_64"),
        KernelPath::Avx512Vnni.is_available(),
    ) {
        (true, true) => 1 + 2 * (107_552 + 455_808 + 35_648 + 9_600),
        (true, false) => 1 + 2 * 107_552,
        (false, _) => 0,
    };
    assert_eq!(prepared, expected);
    // The activations, then the copies of the two Conv1d outputs whose rows carry over
    // between steps (3 x 128 and 2 x 128 int16).
    assert_eq!(
        Policy::arena_bytes(&file).unwrap(),
        53_248 + 2 * (3 + 2) * 128 + 1 + prepared
    );
}

/// The Conv1d rows a step carries over from the last (the fast kernels compute only each
/// carried layer's last row after an episode's first step; the reference ones every row)
/// are the rows a full computation gives, through episodes cut short by `reset` and resumed
/// on another kernel path. A failure means a carried row is stale or shifted wrongly.
#[test]
#[cfg_attr(miri, ignore = "the paper network is minutes a step under Miri")]
fn carried_conv1d_rows_equal_a_full_computation_across_resets() {
    for name in ["paper-rel-0.5.rpol", "paper-rel-0.5-int8.rpol"] {
        let file = fixture(name);
        let run = |k: Kernels| {
            let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
            let mut p = Policy::new(&file, &mut arena).unwrap();
            p.set_kernels(k);
            let paths: Vec<KernelPath> = support::kernel_paths().iter().map(|f| f.path()).collect();
            let mut rng = Rng(23);
            let mut out = Vec::new();
            for step in 0..9 {
                if step == 4 || step == 6 {
                    p.reset();
                }
                if k == Kernels::Fast {
                    p.set_kernel_path(paths[step % paths.len()]).unwrap();
                }
                let mut frame = [0u8; FRAME_BYTES];
                frame.iter_mut().for_each(|b| *b = rng.next_u64() as u8);
                let scalars = [0; 5].map(|_| rng.unit() as f32 * 2.0 - 1.0);
                out.push(p.step(&frame, &scalars));
            }
            out
        };
        assert_eq!(run(Kernels::Fast), run(Kernels::Reference), "{name}");
    }
}
