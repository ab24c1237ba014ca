//! The burn networks of SPEC §3, built from one [`ArchSpec`]: [`Encoder`] (per frame, pretrained
//! as an autoencoder, frozen in PPO) and [`Head`] (on `stack` cached latents + five scalars).
//! [`to_float_net`] turns them into the plain-f32 [`FloatNet`](crate::export::float_net::FloatNet)
//! the exporter quantizes; a test pins that both compute the same function.

pub mod convert;
pub mod encoder;
pub mod head;
pub mod init;

pub use convert::{to_float_net, to_vec};
pub use encoder::{frames_to_tensor, Encoder};
pub use head::Head;

use burn::prelude::*;

/// The training device. Plain CPU (`flex`) by default; it stays a runtime value so a GPU
/// device can be chosen where burn is built with one.
pub fn train_device() -> Device {
    Device::flex().autodiff()
}

/// The device for inference-only work (rollout encoding, evaluation): no autodiff tape.
pub fn infer_device() -> Device {
    Device::flex()
}

/// Sets the rayon pool every parallel part of training uses (burn's flex kernels and the
/// environment stepping). Results depend on the thread count, so it is part of a run's
/// identity. Only the first call in a process takes effect.
pub fn set_threads(threads: usize) -> bool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build_global()
        .is_ok()
}

#[cfg(test)]
mod tests {
    use super::init::Init;
    use super::*;
    use crate::arch::ArchSpec;
    use burn::module::{Param, RunningState};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Non-trivial BN statistics so the fold is really exercised.
    fn randomise_bn(bn: &mut burn::nn::BatchNorm, rng: &mut ChaCha8Rng, dev: &Device) {
        let [c] = bn.gamma.dims();
        let mut t = |lo: f32, hi: f32| {
            let v: Vec<f32> = (0..c).map(|_| rng.gen_range(lo..hi)).collect();
            Tensor::<1>::from_data(TensorData::new(v, [c]), dev)
        };
        bn.gamma = Param::from_tensor(t(0.5, 1.5));
        bn.beta = Param::from_tensor(t(-0.2, 0.2));
        bn.running_mean = RunningState::new(t(-0.3, 0.3));
        bn.running_var = RunningState::new(t(0.5, 2.0));
    }

    #[test]
    fn burn_eval_forward_matches_float_net_on_tiny() {
        let arch = ArchSpec::tiny();
        let dev = infer_device();
        let mut init = Init::new(7, &dev);
        let mut enc = Encoder::new(&arch, &mut init);
        let head = Head::new(&arch, 10, &mut init);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        randomise_bn(&mut enc.stem.bn, &mut rng, &dev);
        for b in &mut enc.blocks {
            if let Some(e) = &mut b.expand {
                randomise_bn(&mut e.bn, &mut rng, &dev);
            }
            randomise_bn(&mut b.dw.bn, &mut rng, &dev);
            randomise_bn(&mut b.project.bn, &mut rng, &dev);
        }
        let net = to_float_net(&arch, &enc, &head);
        assert!(
            net.blocks.iter().any(|b| b.residual),
            "tiny must exercise a residual add"
        );

        let frames: Vec<Vec<u8>> = (0..4)
            .map(|_| (0..64 * 64 * 3).map(|_| rng.gen()).collect())
            .collect();
        let refs: Vec<&[u8]> = frames.iter().map(|f| f.as_slice()).collect();
        let z = to_vec(enc.forward(frames_to_tensor(&refs, [64, 64, 3], &dev)));
        let l = arch.latent as usize;
        let mut latents = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            let want = net.encode(f);
            let got = &z[i * l..(i + 1) * l];
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-4 * (1.0 + w.abs()),
                    "latent {i}: burn {g} vs float {w}"
                );
            }
            assert!(
                want.iter().any(|v| *v > 0.0),
                "latent {i} is all zero: the test is vacuous"
            );
            latents.push(want);
        }

        let scalars = [0.2f32, 0.7, -0.3, 0.1, 0.05];
        let lt = Tensor::<3>::from_data(TensorData::new(latents.concat(), [1, 4, l]), &dev);
        let st = Tensor::<2>::from_data(TensorData::new(scalars.to_vec(), [1, 5]), &dev);
        let (logits, value) = head.forward(lt, st);
        let (want_logits, want_value) = net.head(&latents, &scalars);
        let got = to_vec(logits);
        assert_eq!(got.len(), 10);
        for (g, w) in got.iter().zip(&want_logits) {
            assert!(
                (g - w).abs() <= 1e-4 * (1.0 + w.abs()),
                "logit: burn {g} vs float {w}"
            );
        }
        let v = to_vec(value)[0];
        assert!(
            (v - want_value).abs() <= 1e-4 * (1.0 + want_value.abs()),
            "value {v} vs {want_value}"
        );
    }
}
