//! Autoencoder pretraining of the encoder (SPEC §3): frames from the reference driver with
//! steering noise on the training routes, the encoder plus the paper's decoder (Dense ->
//! unflatten -> 4 x ConvTranspose 3x3 s2, BN + ReLU, Sigmoid last; widths scaled per preset),
//! MSE with route pixels weighted, Adam. Writes the loss curve (CSV + PNG), frames beside
//! reconstructions (PNG) and the encoder.
//!
//! Route recall: the share of a frame's route pixels whose reconstruction is still nearest the
//! route colour (of the BEV palette). The encoder is frozen for PPO, so whatever the
//! reconstructions lose the policy never receives; the route band is a few hundred of 12,288
//! values, and plain MSE lets it fade into the road, so its pixels weigh
//! [`AeConfig::route_weight`] times the others in the loss.
//!
//! Two implementations train the pair ([`AeBackend`]): burn's autodiff and Adam (the reference)
//! and `fastnet::ae` (hand-written passes, the default). Both start from the same initial
//! parameters and draw the same minibatches; the trained parameters and running statistics
//! end up in the burn [`Autoencoder`] either way.

mod decoder;
mod recall;

pub use decoder::{decoder_widths, Autoencoder, Decoder, UpBlock};
pub(crate) use recall::pixel_weight;
use recall::{is_route, route_weights};
pub use recall::{route_recall, write_png, write_reconstructions, RouteRecall};

use crate::arch::ArchSpec;
use crate::envs::{EnvFactory, FRAME_LEN};
use crate::fastnet::ae::FastAe;
use crate::nn::init::{Init, RELU_GAIN};
use crate::nn::{frames_to_tensor, to_vec, Encoder};
use burn::nn::conv::ConvTranspose2d;
use burn::nn::{BatchNorm, Linear};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Pretraining settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AeConfig {
    /// Frames collected from the reference driver (a tenth is held out for validation).
    pub frames: usize,
    /// Parallel collectors (each drives its own environment).
    pub collectors: usize,
    pub steps: usize,
    pub batch: usize,
    pub lr: f64,
    /// Standard deviation-like amplitude of the steering noise added to the driver.
    pub steer_noise: f32,
    /// Weight of route pixels in the loss (others weigh 1).
    #[serde(default = "default_route_weight")]
    pub route_weight: f32,
    /// Which implementation trains. A config without one predates the fast path and was
    /// trained by burn.
    #[serde(default = "AeBackend::reference")]
    pub backend: AeBackend,
}

/// The implementation of the pretraining step. Both compute the same loss, batch norm and
/// Adam; they differ in floating-point rounding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AeBackend {
    /// `fastnet::ae`: hand-written passes, no autodiff tape; weights independent of the
    /// thread count.
    Fast,
    /// burn's autodiff and Adam, the reference the fast path is tested against; its weights
    /// depend on the thread count.
    Burn,
}

impl AeBackend {
    pub fn reference() -> AeBackend {
        AeBackend::Burn
    }

    pub fn from_name(s: &str) -> Option<AeBackend> {
        match s {
            "fast" => Some(AeBackend::Fast),
            "burn" => Some(AeBackend::Burn),
            _ => None,
        }
    }
}

fn default_route_weight() -> f32 {
    ROUTE_WEIGHT
}

/// Route pixels' weight in the loss: chosen by measured route recall on held-out frames.
pub const ROUTE_WEIGHT: f32 = 10.0;

impl AeConfig {
    pub fn for_preset(preset: &str) -> AeConfig {
        match preset {
            "paper" => AeConfig {
                frames: 20_000,
                collectors: 8,
                steps: 3000,
                batch: 64,
                lr: 1e-3,
                steer_noise: 0.3,
                route_weight: ROUTE_WEIGHT,
                backend: AeBackend::Fast,
            },
            "small" => AeConfig {
                frames: 8_000,
                collectors: 8,
                steps: 1500,
                batch: 64,
                lr: 1e-3,
                steer_noise: 0.3,
                route_weight: ROUTE_WEIGHT,
                backend: AeBackend::Fast,
            },
            _ => AeConfig {
                frames: 200,
                collectors: 2,
                steps: 6,
                batch: 16,
                lr: 1e-3,
                steer_noise: 0.3,
                route_weight: ROUTE_WEIGHT,
                backend: AeBackend::Fast,
            },
        }
    }
}

/// Collects frames with the reference driver plus correlated steering noise, each collector
/// on its own environment and seed (deterministic whatever the scheduling).
pub fn collect_frames(
    factory: &EnvFactory,
    cfg: &AeConfig,
    seed: u64,
) -> Vec<Box<[u8; FRAME_LEN]>> {
    let per = cfg.frames.div_ceil(cfg.collectors.max(1));
    let parts: Vec<Vec<Box<[u8; FRAME_LEN]>>> = (0..cfg.collectors.max(1))
        .into_par_iter()
        .map(|i| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(100 + i as u64);
            let mut env = factory(i);
            let mut out = Vec::with_capacity(per);
            let mut obs = env.reset(rng.gen_range(0..env.train_routes()), rng.gen());
            let mut noise = 0f32;
            while out.len() < per {
                out.push(obs.frame.clone());
                let (steer, throttle) = env.expert();
                // An AR(1) wobble: the driver drifts off-centre and recovers, so the frames
                // cover the offsets and headings PPO will see.
                noise = 0.9 * noise + rng.gen_range(-1.0..1.0) * cfg.steer_noise * 0.45;
                let s = env.step((steer + noise).clamp(-1.0, 1.0), throttle);
                obs = if s.done.is_some() {
                    noise = 0.0;
                    env.reset(rng.gen_range(0..env.train_routes()), rng.gen())
                } else {
                    s.obs
                };
            }
            out
        })
        .collect();
    let mut all: Vec<_> = parts.into_iter().flatten().collect();
    all.truncate(cfg.frames);
    all
}

/// Per-frame MSE summed over pixels then averaged (row reductions are deterministic).
fn mse(recon: Tensor<4>, target: Tensor<4>) -> Tensor<1> {
    let [b, c, h, w] = recon.dims();
    (recon - target)
        .square()
        .reshape([b, c * h * w])
        .mean_dim(1)
        .mean()
}

/// [`mse`] with every value weighted by `weights` (same shape).
fn weighted_mse(recon: Tensor<4>, target: Tensor<4>, weights: Tensor<4>) -> Tensor<1> {
    let [b, c, h, w] = recon.dims();
    ((recon - target).square() * weights)
        .reshape([b, c * h * w])
        .mean_dim(1)
        .mean()
}

/// The reconstructions `[B, 3, 64, 64]` and the training loss of `model` on `batch`: the
/// burn path's step (batch norm in training mode when `dev` is an autodiff device, which
/// moves the running statistics), and the fast path's reference.
pub(crate) fn train_forward(
    model: &Autoencoder,
    batch: &[&[u8]],
    route_weight: f32,
    dev: &Device,
) -> (Tensor<4>, Tensor<1>) {
    let x = frames_to_tensor(batch, [64, 64, 3], dev);
    let wts = route_weights(batch, route_weight, dev);
    let recon = model.decoder.forward(model.encoder.forward(x.clone()));
    (recon.clone(), weighted_mse(recon, x, wts))
}

pub struct PretrainReport {
    /// The trained pair in eval mode; the encoder is what PPO uses.
    pub model: Autoencoder,
    /// (step, training minibatch loss).
    pub curve: Vec<(usize, f32)>,
    pub val_loss: f32,
    /// Route recall on the held-out frames.
    pub val_route_recall: RouteRecall,
    /// A few held-out frames, for the reconstruction picture.
    pub held_out: Vec<Box<[u8; FRAME_LEN]>>,
}

/// Draws minibatches: passes over the training frames, each in a fresh shuffle (both
/// backends draw the same ones).
struct Sampler<'a> {
    train: &'a [&'a [u8; FRAME_LEN]],
    rng: ChaCha8Rng,
    order: Vec<usize>,
    pos: usize,
}

impl<'a> Sampler<'a> {
    fn new(train: &'a [&'a [u8; FRAME_LEN]], seed: u64) -> Sampler<'a> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(7);
        let order: Vec<usize> = (0..train.len()).collect();
        Sampler {
            train,
            rng,
            pos: order.len(),
            order,
        }
    }

    /// The next `batch` frames (at most every training frame) into `out`.
    fn fill(&mut self, batch: usize, out: &mut Vec<&'a [u8]>) {
        out.clear();
        while out.len() < batch.min(self.train.len()) {
            if self.pos == self.order.len() {
                self.order.shuffle(&mut self.rng);
                self.pos = 0;
            }
            out.push(self.train[self.order[self.pos]].as_slice());
            self.pos += 1;
        }
    }
}

/// Trains the autoencoder on `frames` and returns the encoder (train-mode BN statistics
/// are kept as its running statistics, used frozen by PPO).
pub fn pretrain(
    arch: &ArchSpec,
    frames: &[Box<[u8; FRAME_LEN]>],
    cfg: &AeConfig,
    seed: u64,
    mut on_step: impl FnMut(usize, f32),
) -> PretrainReport {
    let dev = crate::nn::train_device();
    let mut init = Init::new(seed, &dev);
    let mut model = Autoencoder {
        encoder: Encoder::new(arch, &mut init),
        decoder: Decoder::new(arch, &mut init),
    };
    // Every tenth frame is held out (frames are consecutive per collector, so a contiguous
    // split would hold out one stretch of road).
    let (val, train): (Vec<&[u8; FRAME_LEN]>, Vec<&[u8; FRAME_LEN]>) = if frames.len() < 2 {
        (
            frames.iter().map(|f| &**f).collect(),
            frames.iter().map(|f| &**f).collect(),
        )
    } else {
        let v = frames.iter().step_by(10).map(|f| &**f).collect();
        let t = frames
            .iter()
            .enumerate()
            .filter(|(i, _)| i % 10 != 0)
            .map(|(_, f)| &**f)
            .collect();
        (v, t)
    };
    let mut sampler = Sampler::new(&train, seed);
    let mut batch = Vec::with_capacity(cfg.batch);
    let mut curve = Vec::with_capacity(cfg.steps);
    match cfg.backend {
        AeBackend::Burn => {
            let mut optim = AdamConfig::new().init();
            for step in 0..cfg.steps {
                sampler.fill(cfg.batch, &mut batch);
                let (_, loss) = train_forward(&model, &batch, cfg.route_weight, &dev);
                let l = to_vec(loss.clone().detach())[0];
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(cfg.lr, model, grads);
                curve.push((step, l));
                on_step(step, l);
            }
        }
        AeBackend::Fast => {
            let mut fast = FastAe::from_burn(arch, &model);
            for step in 0..cfg.steps {
                sampler.fill(cfg.batch, &mut batch);
                let l = fast.step(&batch, cfg.route_weight, cfg.lr);
                curve.push((step, l));
                on_step(step, l);
            }
            model = fast.to_burn(model);
        }
    }
    let val_loss = eval_loss(&model, &val);
    let val_owned: Vec<Box<[u8; FRAME_LEN]>> = val.iter().map(|f| Box::new(**f)).collect();
    let val_route_recall = route_recall(&model, &val);
    // The picture shows frames with route on them where there are some.
    let mut shown: Vec<Box<[u8; FRAME_LEN]>> = val_owned
        .iter()
        .filter(|f| f.chunks_exact(3).any(is_route))
        .take(8)
        .cloned()
        .collect();
    if shown.len() < 8 {
        shown.extend(val_owned.iter().take(8 - shown.len()).cloned());
    }
    PretrainReport {
        model: model.valid(),
        curve,
        val_loss,
        val_route_recall,
        held_out: shown,
    }
}

/// Mean per-frame MSE of `model` (eval mode) on `frames`.
pub fn eval_loss(model: &Autoencoder, frames: &[&[u8; FRAME_LEN]]) -> f32 {
    let m = model.valid();
    let dev = crate::nn::infer_device();
    let mut sum = 0f64;
    for chunk in frames.chunks(64) {
        let refs: Vec<&[u8]> = chunk.iter().map(|f| f.as_slice()).collect();
        let x = frames_to_tensor(&refs, [64, 64, 3], &dev);
        let l = to_vec(mse(m.decoder.forward(m.encoder.forward(x.clone())), x))[0];
        sum += l as f64 * chunk.len() as f64;
    }
    (sum / frames.len().max(1) as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::recall::nearest_colour;
    use super::*;
    use crate::envs::{DrivingEnv, ToyLane};

    #[test]
    fn route_recall_counts_route_pixels_reconstructed_nearest_the_route_colour() {
        let road = sim::bev::PALETTE[2];
        let route = sim::bev::ROUTE_RGB;
        // Four pixels: route, route, road, route.
        let frame: Vec<u8> = [route, route, road, route].concat();
        let f = |c: [u8; 3]| c.map(|v| f32::from(v) / 255.0);
        // Route kept; route faded (kept only if still nearest green); a road pixel (not
        // counted); route lost to the road.
        let faded = [0.3, 0.7, 0.3];
        let recon: Vec<f32> = [f(route), faded, f(road), f(road)].concat();
        let mut rr = RouteRecall::default();
        rr.add(&frame, &recon);
        assert_eq!(rr.route_px, 3);
        assert_eq!(rr.kept, 1 + u64::from(nearest_colour(faded) == 4));
        assert_eq!(nearest_colour(f(road)), 2);
        assert!(rr.recall() < 1.0);
        assert_eq!(
            RouteRecall::default().recall(),
            1.0,
            "no route pixel: nothing lost"
        );
    }

    #[test]
    fn route_pixels_weigh_more_in_the_loss() {
        let dev = crate::nn::infer_device();
        let mut frame = vec![0u8; FRAME_LEN];
        frame[..3].copy_from_slice(&sim::bev::ROUTE_RGB);
        let w = to_vec(route_weights(&[&frame], 10.0, &dev).permute([0, 2, 3, 1]));
        assert_eq!(&w[..6], &[10.0, 10.0, 10.0, 1.0, 1.0, 1.0]);
        assert_eq!(w.iter().filter(|&&x| x == 10.0).count(), 3);
    }

    #[test]
    fn decoder_restores_the_frame_size_and_training_lowers_the_loss_on_both_backends() {
        let arch = ArchSpec::tiny();
        let factory = |_i: usize| -> Box<dyn DrivingEnv> { Box::new(ToyLane::default()) };
        let mut cfg = AeConfig {
            frames: 64,
            collectors: 2,
            steps: 12,
            batch: 16,
            lr: 3e-3,
            steer_noise: 0.3,
            route_weight: ROUTE_WEIGHT,
            backend: AeBackend::Burn,
        };
        let frames = collect_frames(&factory, &cfg, 1);
        assert_eq!(frames.len(), 64);
        assert_eq!(
            frames,
            collect_frames(&factory, &cfg, 1),
            "collection is deterministic"
        );
        let burn = pretrain(&arch, &frames, &cfg, 5, |_, _| {});
        cfg.backend = AeBackend::Fast;
        let fast = pretrain(&arch, &frames, &cfg, 5, |_, _| {});
        for rep in [&burn, &fast] {
            let first = rep.curve[0].1;
            let last = rep.curve.last().unwrap().1;
            assert!(last < first, "loss did not fall: {first} -> {last}");
            assert!(rep.val_loss.is_finite());
        }
        // Same initial parameters and the same first minibatch: the same first loss. The
        // later ones drift apart only by rounding.
        let (b0, f0) = (burn.curve[0].1, fast.curve[0].1);
        assert!(
            (b0 - f0).abs() <= 1e-4 * b0,
            "first loss: burn {b0} vs fast {f0}"
        );
        let (bl, fl) = (burn.val_loss, fast.val_loss);
        assert!(
            (bl - fl).abs() <= 0.05 * bl,
            "held-out loss: burn {bl} vs fast {fl}"
        );
    }

    #[test]
    fn a_config_without_a_backend_was_trained_by_burn() {
        let mut v = serde_json::to_value(AeConfig::for_preset("small")).unwrap();
        assert_eq!(v["backend"], "fast");
        v.as_object_mut().unwrap().remove("backend");
        let old: AeConfig = serde_json::from_value(v).unwrap();
        assert_eq!(old.backend, AeBackend::Burn);
    }
}
