//! The fast path against its reference, burn: the same forward outputs, the same PPO
//! gradients, the same Adam step, and weights that do not depend on the thread count.

use super::layout::HeadLayout;
use super::update::{normalised_advantages, FastHead};
use crate::arch::ArchSpec;
use crate::nn::init::Init;
use crate::nn::{infer_device, to_vec, train_device, Head};
use crate::ppo::buffer::Rollout;
use crate::ppo::update::minibatch_loss;
use crate::ppo::PpoConfig;
use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ACTIONS: usize = 7;

fn rollout(fast: &mut FastHead, n: usize, seed: u64) -> Rollout {
    super::peer::random_rollout(fast, n, seed)
}

fn head(arch: &ArchSpec, seed: u64, dev: &Device) -> Head {
    Head::new(arch, ACTIONS, &mut Init::new(seed, dev))
}

/// `|a - b| <= rtol * (|b| + 1e-3 * max |b|)`: relative, with an absolute floor for entries
/// much smaller than the largest (long sums that cancel).
fn close(a: &[f32], b: &[f32], rtol: f32, what: &str) {
    close_with(a, b, rtol, 1e-3, what)
}

fn close_with(a: &[f32], b: &[f32], rtol: f32, floor: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let scale = b.iter().fold(0f32, |m, v| m.max(v.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= rtol * (y.abs() + floor * scale),
            "{what}[{i}]: fast {x} vs burn {y} (largest |burn| {scale})"
        );
    }
}

#[test]
fn flatten_and_unflatten_round_trip_every_parameter() {
    let arch = ArchSpec::small();
    let dev = infer_device();
    let h = head(&arch, 3, &dev);
    let l = HeadLayout::new(&arch, ACTIONS);
    let flat = l.flatten(&h);
    assert_eq!(flat.len(), l.len);
    let moved: Vec<f32> = flat.iter().map(|v| v * 2.0 + 1.0).collect();
    let h2 = l.unflatten(&moved, head(&arch, 4, &dev));
    assert_eq!(l.flatten(&h2), moved);
}

#[test]
fn forward_matches_burns_head_on_the_small_and_paper_presets() {
    for arch in [ArchSpec::small(), ArchSpec::paper(), ArchSpec::tiny()] {
        let dev = infer_device();
        let h = head(&arch, 5, &dev);
        let mut fast = FastHead::from_burn(&arch, ACTIONS, &h);
        // 70 samples: more than one chunk in `infer`.
        let r = rollout(&mut fast, 70, 1);
        let (mut logits, mut values) = (Vec::new(), Vec::new());
        fast.infer(&r.latents, &r.scalars, &mut logits, &mut values);
        let (stack, lat) = (arch.stack as usize, arch.latent as usize);
        let lt = Tensor::<3>::from_data(TensorData::new(r.latents.clone(), [70, stack, lat]), &dev);
        let sc: Vec<f32> = r.scalars.iter().flatten().copied().collect();
        let st = Tensor::<2>::from_data(TensorData::new(sc, [70, 5]), &dev);
        let (bl, bv) = h.forward(lt, st);
        close(
            &logits,
            &to_vec(bl),
            1e-4,
            &format!("{} logits", arch.preset),
        );
        close(
            &values,
            &to_vec(bv),
            1e-4,
            &format!("{} values", arch.preset),
        );
    }
}

struct GradCollect<'a> {
    grads: &'a GradientsParams,
    out: Vec<f32>,
}

impl ModuleVisitor for GradCollect<'_> {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        match self.grads.get::<D>(p.id) {
            Some(g) => self.out.extend(to_vec(g)),
            None => self
                .out
                .extend(std::iter::repeat_n(0.0, p.val().dims().iter().product())),
        }
    }
}

#[test]
fn ppo_gradients_and_adam_steps_match_burns_autodiff_and_optimizer() {
    for arch in [ArchSpec::small(), ArchSpec::tiny()] {
        let dev = train_device();
        let h = head(&arch, 9, &dev);
        let mut fast = FastHead::from_burn(&arch, ACTIONS, &h);
        // 200 samples: three full chunks and a partial one.
        let buf = rollout(&mut fast, 200, 2);
        let mb: Vec<usize> = (0..200).rev().collect();
        let mut adv = Vec::new();
        normalised_advantages(&buf, &mb, &mut adv);
        let cfg = PpoConfig::small();
        let stats = fast.minibatch_grad(&buf, &mb, &adv, &cfg);
        let stack = arch.stack as usize;
        let (loss, parts, _) = minibatch_loss(&h, &buf, &mb, &adv, &cfg, ACTIONS, stack, &dev);
        let grads = GradientsParams::from_grads(loss.backward(), &h);
        let mut c = GradCollect {
            grads: &grads,
            out: Vec::new(),
        };
        h.visit(&mut c);
        let what = format!("{} gradient", arch.preset);
        close(fast.grad(), &c.out, 2e-3, &what);
        assert!(c.out.iter().any(|g| g.abs() > 1e-3), "{what}: all zero");
        for (f, b, n) in [
            (stats.policy_loss, parts.policy_loss, "policy loss"),
            (stats.value_loss, parts.value_loss, "value loss"),
            (stats.entropy, parts.entropy, "entropy"),
        ] {
            assert!((f - b).abs() <= 1e-4 * (1.0 + b.abs()), "{n}: {f} vs {b}");
        }
        // The same gradient through burn's Adam and ours, twice (bias correction at t = 1, 2).
        let g = c.out.clone();
        let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
        let mut bh = h.clone();
        let l = fast.layout.clone();
        let mut p = l.flatten(&h);
        let mut adam = super::Adam::new(l.len);
        for _ in 0..2 {
            bh = optim.step(3e-4, bh.clone(), as_grads(&bh, &g));
            adam.step(&mut p, &g, 3e-4);
        }
        close(
            &p,
            &l.flatten(&bh),
            1e-5,
            &format!("{} after two Adam steps", arch.preset),
        );
    }
}

/// `flat` (layout order) as burn gradients of `h`'s parameters.
fn as_grads(h: &Head, flat: &[f32]) -> GradientsParams {
    struct Reg<'a> {
        flat: &'a [f32],
        at: usize,
        out: GradientsParams,
    }
    impl ModuleVisitor for Reg<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            let dims = p.val().dims();
            let n: usize = dims.iter().product();
            let v = self.flat[self.at..self.at + n].to_vec();
            self.at += n;
            let t = Tensor::<D>::from_data(TensorData::new(v, dims), &infer_device());
            self.out.register(p.id, t);
        }
    }
    let mut r = Reg {
        flat,
        at: 0,
        out: GradientsParams::new(),
    };
    h.visit(&mut r);
    r.out
}

#[test]
fn an_update_gives_the_same_weights_on_one_thread_and_on_two() {
    let arch = ArchSpec::small();
    let h = head(&arch, 13, &infer_device());
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut fast = FastHead::from_burn(&arch, ACTIONS, &h);
            let buf = rollout(&mut fast, 300, 4);
            let cfg = PpoConfig {
                epochs: 2,
                ..PpoConfig::small()
            };
            let mut rng = ChaCha8Rng::seed_from_u64(1);
            fast.update(&buf, &cfg, 3e-4, &mut rng);
            fast.params
        })
    };
    let (one, two) = (run(1), run(2));
    let before = HeadLayout::new(&arch, ACTIONS).flatten(&h);
    assert_ne!(one, before, "the update changed nothing");
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(
        bits(&one),
        bits(&two),
        "1 and 2 threads give different weights"
    );
}

#[test]
fn fast_encoder_gives_float_nets_latents() {
    use crate::export::float_net::FloatNet;
    for arch in [ArchSpec::small(), ArchSpec::paper()] {
        let net = FloatNet::random(&arch, 21);
        let fast = super::FastEncoder::new(net.clone());
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let frames: Vec<Vec<u8>> = (0..3)
            .map(|_| (0..64 * 64 * 3).map(|_| rng.gen()).collect())
            .collect();
        let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        let got = fast.encode(&refs);
        for (f, z) in frames.iter().zip(&got) {
            let want = net.encode(f);
            assert!(
                want.iter().any(|v| *v > 0.0),
                "{}: latent all zero",
                arch.preset
            );
            // A latent sums 1,280 products: entries near zero keep only an absolute match.
            close_with(z, &want, 1e-4, 0.1, &format!("{} latent", arch.preset));
        }
    }
}
