//! Autoencoder pretraining of the encoder (SPEC §3): frames from the reference driver with
//! steering noise on the training routes, the encoder plus the paper's decoder (Dense ->
//! unflatten -> 4 x ConvTranspose 3x3 s2, BN + ReLU, Sigmoid last; widths scaled per preset),
//! MSE, Adam. Writes the loss curve (CSV + PNG), frames beside reconstructions (PNG) and the
//! encoder.

use crate::arch::ArchSpec;
use crate::envs::{EnvFactory, FRAME_LEN};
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
}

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
            },
            "small" => AeConfig {
                frames: 8_000,
                collectors: 8,
                steps: 1500,
                batch: 64,
                lr: 1e-3,
                steer_noise: 0.3,
            },
            _ => AeConfig {
                frames: 200,
                collectors: 2,
                steps: 6,
                batch: 16,
                lr: 1e-3,
                steer_noise: 0.3,
            },
        }
    }
}

/// Decoder widths after the unflatten: the paper's 64, 32, 16 scaled with the encoder.
pub fn decoder_widths(arch: &ArchSpec) -> [usize; 3] {
    match arch.preset.as_str() {
        "paper" => [64, 32, 16],
        "small" => [32, 16, 8],
        _ => [16, 8, 4],
    }
}

#[derive(Module, Debug)]
pub struct UpBlock {
    pub conv: ConvTranspose2d,
    pub bn: Option<BatchNorm>,
}

#[derive(Module, Debug)]
pub struct Decoder {
    pub dense: Linear,
    pub ups: Vec<UpBlock>,
    pub c: usize,
    pub hw: usize,
}

fn conv_t(init: &mut Init, cin: usize, cout: usize) -> ConvTranspose2d {
    let w = init.uniform(cin * cout * 9, cin * 9, RELU_GAIN);
    ConvTranspose2d {
        weight: init.tensor(w, [cin, cout, 3, 3]),
        bias: Some(init.tensor(vec![0.0; cout], [cout])),
        stride: [2, 2],
        kernel_size: [3, 3],
        dilation: [1, 1],
        groups: 1,
        // (in - 1) * 2 - 2 + 3 + 1 = 2 * in: each layer doubles the size.
        padding: [1, 1],
        padding_out: [1, 1],
        channels: [cin, cout],
    }
}

impl Decoder {
    pub fn new(arch: &ArchSpec, init: &mut Init) -> Decoder {
        let [hw, _, c] = arch.encoder_out();
        let (hw, c) = (hw as usize, c as usize);
        let w = decoder_widths(arch);
        let chans = [c, w[0], w[1], w[2], arch.frame[2] as usize];
        let ups = (0..4)
            .map(|i| UpBlock {
                conv: conv_t(init, chans[i], chans[i + 1]),
                bn: (i < 3).then(|| init.batch_norm(chans[i + 1])),
            })
            .collect();
        Decoder {
            dense: init.linear(arch.latent as usize, hw * hw * c, RELU_GAIN),
            ups,
            c,
            hw,
        }
    }

    /// Latents `[B, latent]` -> frames `[B, 3, 64, 64]` in (0, 1).
    pub fn forward(&self, z: Tensor<2>) -> Tensor<4> {
        let [b, _] = z.dims();
        let mut x = relu(self.dense.forward(z)).reshape([b, self.c, self.hw, self.hw]);
        for u in &self.ups {
            x = u.conv.forward(x);
            x = match &u.bn {
                Some(bn) => relu(bn.forward(x)),
                None => sigmoid(x),
            };
        }
        x
    }
}

#[derive(Module, Debug)]
pub struct Autoencoder {
    pub encoder: Encoder,
    pub decoder: Decoder,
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

pub struct PretrainReport {
    /// The trained pair in eval mode; the encoder is what PPO uses.
    pub model: Autoencoder,
    /// (step, training minibatch loss).
    pub curve: Vec<(usize, f32)>,
    pub val_loss: f32,
    /// A few held-out frames, for the reconstruction picture.
    pub held_out: Vec<Box<[u8; FRAME_LEN]>>,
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
    let mut optim = AdamConfig::new().init();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(7);
    let mut order: Vec<usize> = (0..train.len()).collect();
    let mut pos = order.len();
    let mut curve = Vec::with_capacity(cfg.steps);
    for step in 0..cfg.steps {
        let mut batch = Vec::with_capacity(cfg.batch);
        while batch.len() < cfg.batch.min(train.len()) {
            if pos == order.len() {
                order.shuffle(&mut rng);
                pos = 0;
            }
            batch.push(train[order[pos]].as_slice());
            pos += 1;
        }
        let x = frames_to_tensor(&batch, [64, 64, 3], &dev);
        let loss = mse(model.decoder.forward(model.encoder.forward(x.clone())), x);
        let l = to_vec(loss.clone().detach())[0];
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(cfg.lr, model, grads);
        curve.push((step, l));
        on_step(step, l);
    }
    let val_loss = eval_loss(&model, &val);
    PretrainReport {
        model: model.valid(),
        curve,
        val_loss,
        held_out: val.iter().take(8).map(|f| Box::new(**f)).collect(),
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

/// Writes `frames` (top row) beside their reconstructions (bottom row) as a PNG.
pub fn write_reconstructions(
    path: &Path,
    model: &Autoencoder,
    frames: &[&[u8]],
) -> std::io::Result<()> {
    let m = model.valid();
    let dev = crate::nn::infer_device();
    let x = frames_to_tensor(frames, [64, 64, 3], &dev);
    let r = to_vec(
        m.decoder
            .forward(m.encoder.forward(x))
            .permute([0, 2, 3, 1]),
    );
    let n = frames.len();
    let (w, h) = (n * 66, 2 * 66);
    let mut img = vec![255u8; w * h * 3];
    for (i, f) in frames.iter().enumerate() {
        for y in 0..64 {
            for xx in 0..64 {
                for c in 0..3 {
                    let src = (y * 64 + xx) * 3 + c;
                    img[((1 + y) * w + i * 66 + 1 + xx) * 3 + c] = f[src];
                    let v = r[i * FRAME_LEN + src];
                    img[((67 + y) * w + i * 66 + 1 + xx) * 3 + c] =
                        (v.clamp(0.0, 1.0) * 255.0).round() as u8;
                }
            }
        }
    }
    write_png(path, w as u32, h as u32, &img)
}

/// An RGB8 PNG through a temp file and rename.
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> std::io::Result<()> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(std::io::Error::other)?;
        wr.write_image_data(rgb).map_err(std::io::Error::other)?;
    }
    crate::checkpoint::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envs::{DrivingEnv, ToyLane};

    #[test]
    fn decoder_restores_the_frame_size_and_training_lowers_the_loss() {
        let arch = ArchSpec::tiny();
        let factory = |_i: usize| -> Box<dyn DrivingEnv> { Box::new(ToyLane::default()) };
        let cfg = AeConfig {
            frames: 64,
            collectors: 2,
            steps: 12,
            batch: 16,
            lr: 3e-3,
            steer_noise: 0.3,
        };
        let frames = collect_frames(&factory, &cfg, 1);
        assert_eq!(frames.len(), 64);
        assert_eq!(
            frames,
            collect_frames(&factory, &cfg, 1),
            "collection is deterministic"
        );
        let rep = pretrain(&arch, &frames, &cfg, 5, |_, _| {});
        let first = rep.curve[0].1;
        let last = rep.curve.last().unwrap().1;
        assert!(last < first, "loss did not fall: {first} -> {last}");
        assert!(rep.val_loss.is_finite());
    }
}
