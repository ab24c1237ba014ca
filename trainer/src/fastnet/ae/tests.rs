//! The autoencoder's fast path against its reference, burn's `Autoencoder` trained as
//! `autoencoder::pretrain` trains it: the same reconstructions and loss, every parameter's
//! gradient, the running statistics, the parameters after Adam steps, and weights that do not
//! depend on the thread count.

use super::layout::{AeLayout, Entry, Slot};
use super::FastAe;
use crate::arch::ArchSpec;
use crate::autoencoder::{train_forward, Autoencoder, Decoder, ROUTE_WEIGHT};
use crate::nn::init::Init;
use crate::nn::{infer_device, to_vec, train_device, Encoder};
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn model(arch: &ArchSpec, seed: u64, dev: &Device) -> Autoencoder {
    let mut init = Init::new(seed, dev);
    Autoencoder {
        encoder: Encoder::new(arch, &mut init),
        decoder: Decoder::new(arch, &mut init),
    }
}

/// BEV-like frames: palette colours with route pixels (weighted in the loss) and some noise.
fn frames(n: usize, seed: u64) -> Vec<Vec<u8>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            (0..64 * 64)
                .flat_map(|_| match rng.gen_range(0..10) {
                    0 | 1 => sim::bev::ROUTE_RGB,
                    2 => [rng.gen(), rng.gen(), rng.gen()],
                    k => sim::bev::PALETTE[k % 4],
                })
                .collect()
        })
        .collect()
}

fn refs(f: &[Vec<u8>]) -> Vec<&[u8]> {
    f.iter().map(|v| v.as_slice()).collect()
}

/// `|a - b| / |b|` over whole vectors.
fn rel_err(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let d: f64 = a.iter().zip(b).map(|(x, y)| f64::from(x - y).powi(2)).sum();
    let n: f64 = b.iter().map(|y| f64::from(*y).powi(2)).sum();
    (d / n.max(1e-30)).sqrt()
}

fn norm(a: &[f32]) -> f64 {
    a.iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt()
}

fn slice<'a>(e: &Entry, params: &'a [f32], stats: &'a [f32]) -> &'a [f32] {
    match e.slot {
        Slot::Param(at) => &params[at..at + e.numel()],
        Slot::Stat(at) => &stats[at..at + e.numel()],
    }
}

/// burn's gradients of `m`'s parameters, in layout order (zero where burn has none).
fn burn_grads(m: &Autoencoder, grads: &GradientsParams) -> Vec<f32> {
    struct Collect<'a> {
        grads: &'a GradientsParams,
        out: Vec<f32>,
    }
    impl ModuleVisitor for Collect<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.get::<D>(p.id) {
                self.out.extend(to_vec(g));
            }
        }
    }
    let mut c = Collect {
        grads,
        out: Vec::new(),
    };
    m.visit(&mut c);
    c.out
}

#[test]
fn layout_matches_burns_tensors_and_round_trips() {
    for arch in [ArchSpec::tiny(), ArchSpec::small()] {
        let dev = infer_device();
        let m = model(&arch, 3, &dev);
        let l = AeLayout::new(&arch);
        // `flatten` checks every name and shape against burn's visitor.
        let (p, s) = l.flatten(&m);
        assert_eq!(p.len(), l.n_params);
        assert!(s.contains(&1.0), "running variances start at 1");
        let p2: Vec<f32> = p.iter().map(|v| v * 2.0 + 1.0).collect();
        let s2: Vec<f32> = s.iter().map(|v| v - 0.5).collect();
        let back = l.unflatten(&p2, &s2, model(&arch, 4, &dev));
        assert_eq!(l.flatten(&back), (p2, s2), "{}", arch.preset);
        let residuals = l.units.iter().filter(|u| u.residual.is_some()).count();
        assert!(residuals > 0, "{}: no residual block", arch.preset);
    }
}

/// One minibatch through both: the fast loss and gradient, burn's recon, loss, gradients
/// (layout order) and the model after its training-mode forward.
struct OneBatch {
    fast: FastAe,
    fast_loss: f32,
    fast_recon: Vec<f32>,
    burn_loss: f32,
    burn_recon: Vec<f32>,
    burn_grad: Vec<f32>,
    burn_stats: Vec<f32>,
}

fn one_batch(arch: &ArchSpec, b: usize, seed: u64) -> OneBatch {
    let dev = train_device();
    let m = model(arch, seed, &dev);
    let f = frames(b, seed + 100);
    let batch = refs(&f);
    let mut fast = FastAe::from_burn(arch, &m);
    let fast_loss = fast.gradient(&batch, ROUTE_WEIGHT);
    let mut fast_recon = Vec::new();
    fast.reconstructions(&mut fast_recon);
    let (recon, loss) = train_forward(&m, &batch, ROUTE_WEIGHT, &dev);
    let burn_recon = to_vec(recon.clone().detach().permute([0, 2, 3, 1]));
    let burn_loss = to_vec(loss.clone().detach())[0];
    let grads = GradientsParams::from_grads(loss.backward(), &m);
    let burn_grad = burn_grads(&m, &grads);
    // `valid` folds in the running statistics' pending update (burn applies one a forward
    // late otherwise).
    let (_, burn_stats) = fast.layout.flatten(&m.valid());
    OneBatch {
        fast,
        fast_loss,
        fast_recon,
        burn_loss,
        burn_recon,
        burn_grad,
        burn_stats,
    }
}

#[test]
fn reconstructions_loss_gradients_and_running_statistics_match_burn() {
    // 20 frames: two full chunks and a partial one. `small` on fewer frames, for time.
    for (arch, b) in [(ArchSpec::tiny(), 20), (ArchSpec::small(), 10)] {
        let r = one_batch(&arch, b, 11);
        let what = &arch.preset;
        assert_eq!(r.fast_recon.len(), r.burn_recon.len());
        let e = rel_err(&r.fast_recon, &r.burn_recon);
        assert!(e <= 1e-4, "{what}: reconstructions differ by {e:e}");
        let (fl, bl) = (r.fast_loss, r.burn_loss);
        assert!(
            (fl - bl).abs() <= 1e-4 * bl,
            "{what}: loss fast {fl} vs burn {bl}"
        );

        let l = &r.fast.layout;
        assert_eq!(
            r.burn_grad.len(),
            l.n_params,
            "{what}: burn grads every parameter"
        );
        let params: Vec<&Entry> = l
            .entries
            .iter()
            .filter(|e| matches!(e.slot, Slot::Param(_)))
            .collect();
        let largest = params
            .iter()
            .map(|e| norm(slice(e, &r.burn_grad, &[])))
            .fold(0.0, f64::max);
        let mut zeros = 0;
        for e in &params {
            let f = slice(e, r.fast.grad(), &[]);
            let b = slice(e, &r.burn_grad, &[]);
            if norm(b) <= 1e-6 * largest {
                // Zero but for rounding: batch norm undoes a shift of its input (a bias
                // before it, beta of a projection into a convolution) or a scale (gamma
                // before ReLU, with beta still 0, and a convolution).
                assert!(
                    norm(f) <= 1e-6 * largest,
                    "{what} {}: burn's gradient is {:e}, fast {:e}",
                    e.name,
                    norm(b),
                    norm(f)
                );
                zeros += 1;
                continue;
            }
            let err = rel_err(f, b);
            // f32 sums in burn's order against ours. Batch norm's backward pass subtracts
            // two nearly equal means; with the tiny preset's few values a channel that
            // cancellation grows the rounding to about 6e-3 below the decoder's last
            // blocks (seen in a release build), where the small preset stays under 1e-5.
            // A wrong gradient is off by order 1.
            let tol = if arch.preset == "tiny" { 1e-2 } else { 1e-4 };
            assert!(err <= tol, "{what} {}: gradient differs by {err:e}", e.name);
        }
        assert!(
            zeros * 4 < params.len(),
            "{what}: {zeros} of {} gradients are zero",
            params.len()
        );

        let err = rel_err(&r.fast.stats, &r.burn_stats);
        assert!(err <= 1e-5, "{what}: running statistics differ by {err:e}");
        let (_, before) = l.flatten(&model(&arch, 11, &infer_device()));
        assert!(
            rel_err(&r.fast.stats, &before) > 1e-3,
            "{what}: the step left the running statistics as they were"
        );
    }
}

#[test]
fn parameters_after_five_adam_steps_match_burns_optimizer() {
    let arch = ArchSpec::tiny();
    let dev = train_device();
    let lr = 1e-3;
    let mut m = model(&arch, 21, &dev);
    let mut fast = FastAe::from_burn(&arch, &m);
    let l = fast.layout.clone();
    let (p0, _) = l.flatten(&m);
    let mut optim = AdamConfig::new().init();
    for step in 0..5 {
        let f = frames(12, 200 + step);
        let batch = refs(&f);
        fast.step(&batch, ROUTE_WEIGHT, lr);
        let (_, loss) = train_forward(&m, &batch, ROUTE_WEIGHT, &dev);
        let grads = GradientsParams::from_grads(loss.backward(), &m);
        m = optim.step(lr, m, grads);
    }
    let (pb, sb) = l.flatten(&m.valid());
    let mut moved_a_lot = 0;
    let mut tensors = 0;
    for e in &l.entries {
        let (f, b) = (slice(e, &fast.params, &fast.stats), slice(e, &pb, &sb));
        let rms = |v: &[f32]| norm(v) / (v.len() as f64).sqrt();
        let d: Vec<f32> = f.iter().zip(b).map(|(a, b)| a - b).collect();
        if let Slot::Stat(_) = e.slot {
            // The floor: a mean of what only the noise-driven parameters feed (a convolution of
            // a batch norm's output, whose mean is its beta) is noise too.
            assert!(
                rms(&d) <= 1e-4 * rms(b) + 1e-6,
                "{}: running statistic differs by {:e} (rms {:e})",
                e.name,
                rms(&d),
                rms(b)
            );
            continue;
        }
        let start = slice(e, &p0, &[]);
        let moved = |p: &[f32]| p.iter().zip(start).map(|(a, b)| a - b).collect::<Vec<_>>();
        let (df, db) = (moved(f), moved(b));
        let d: Vec<f32> = df.iter().zip(&db).map(|(a, b)| a - b).collect();
        // Adam moves a parameter by about `lr` a step whatever its gradient's size, but the
        // gradients that are zero but for rounding (see above) sit below its epsilon: those
        // barely move, in both. Gradients near epsilon pass their rounding on to the step
        // (as gamma before ReLU, zero at first): hence 1e-2.
        if rms(&db) < 1e-2 * lr {
            assert!(
                rms(&df) < 1e-2 * lr,
                "{}: moved by {:e}, burn's by {:e}",
                e.name,
                rms(&df),
                rms(&db)
            );
        } else {
            assert!(
                rms(&d) <= 1e-2 * rms(&db),
                "{}: Adam's displacement differs by {:e} (rms {:e})",
                e.name,
                rms(&d),
                rms(&db)
            );
        }
        tensors += 1;
        moved_a_lot += usize::from(rms(&db) >= lr);
    }
    assert!(
        moved_a_lot * 4 > tensors * 3,
        "only {moved_a_lot} of {tensors} tensors moved by lr"
    );
}

#[test]
fn training_gives_the_same_bits_on_one_thread_and_on_two() {
    let arch = ArchSpec::tiny();
    let m = model(&arch, 31, &infer_device());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut fast = FastAe::from_burn(&arch, &m);
            for step in 0..3 {
                let f = frames(20, 300 + step);
                fast.step(&refs(&f), ROUTE_WEIGHT, 1e-3);
            }
            (fast.params, fast.stats)
        })
    };
    let (one, two) = (run(1), run(2));
    let before = AeLayout::new(&arch).flatten(&m);
    assert_ne!(one.0, before.0, "the steps changed no parameter");
    assert_ne!(one.1, before.1, "the steps changed no running statistic");
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&one.0), bits(&two.0), "parameters differ");
    assert_eq!(bits(&one.1), bits(&two.1), "running statistics differ");
}
