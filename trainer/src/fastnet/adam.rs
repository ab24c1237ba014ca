//! Adam exactly as burn's `AdamConfig` computes it (beta 0.9 / 0.999, eps 1e-5 as SB3 sets it):
//! `p -= lr * m * (sqrt(1 - b2^t) / (1 - b1^t)) / (sqrt(v) + eps * sqrt(1 - b2^t))`, and its
//! state file `adam.bin` in a checkpoint.
//!
//! `adam.bin`: the 8 bytes `REINSAD1`, then `t` and `n` as u64 little-endian, then `m` and `v`
//! as `n` f32 little-endian each.

use crate::checkpoint::CheckpointError;
use rayon::prelude::*;
use std::path::Path;

const MAGIC: &[u8; 8] = b"REINSAD1";
const BETA1: f32 = 0.9;
const BETA2: f32 = 0.999;
const EPS: f32 = 1e-5;

#[derive(Clone, Debug, PartialEq)]
pub struct Adam {
    pub m: Vec<f32>,
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

impl Adam {
    pub fn new(n: usize) -> Adam {
        Adam {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        self.step_scaled(params, grads, 1.0, lr)
    }

    /// A step on `grads * scale` (the norm clip's factor; 1 leaves them as they are), on the
    /// rayon pool in blocks: every element's arithmetic is its own, so any split gives the
    /// same bits.
    pub fn step_scaled(&mut self, params: &mut [f32], grads: &[f32], scale: f32, lr: f32) {
        assert_eq!(params.len(), self.m.len(), "Adam: parameter count");
        assert_eq!(grads.len(), self.m.len(), "Adam: gradient count");
        self.t += 1;
        let t = self.t.min(i32::MAX as u64) as i32;
        let bc2 = (1.0 - BETA2.powi(t)).sqrt();
        let factor = bc2 / (1.0 - BETA1.powi(t));
        let eps = EPS * bc2;
        const BLOCK: usize = 16 * 1024;
        params
            .par_chunks_mut(BLOCK)
            .zip(grads.par_chunks(BLOCK))
            .zip(
                self.m
                    .par_chunks_mut(BLOCK)
                    .zip(self.v.par_chunks_mut(BLOCK)),
            )
            .for_each(|((p, g), (m, v))| {
                for (((p, g), m), v) in p.iter_mut().zip(g).zip(m).zip(v) {
                    // Scaling first, as clipping the gradient and then stepping would.
                    let g = if scale < 1.0 { g * scale } else { *g };
                    *m = *m * BETA1 + g * (1.0 - BETA1);
                    *v = *v * BETA2 + g * g * (1.0 - BETA2);
                    *p -= lr * (*m * factor / (v.sqrt() + eps));
                }
            });
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(24 + 8 * self.m.len());
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&self.t.to_le_bytes());
        out.extend_from_slice(&(self.m.len() as u64).to_le_bytes());
        for x in self.m.iter().chain(&self.v) {
            out.extend_from_slice(&x.to_le_bytes());
        }
        out
    }

    /// Reads `adam.bin` for a head of `n` parameters.
    pub fn from_bytes(bytes: &[u8], n: usize, path: &Path) -> Result<Adam, CheckpointError> {
        let corrupt = |expected: String, found: String| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            expected,
            found,
        };
        if bytes.len() < 24 || &bytes[..8] != MAGIC {
            return Err(corrupt(
                "an Adam state starting with REINSAD1".into(),
                format!(
                    "{} bytes starting {:?}",
                    bytes.len(),
                    &bytes[..bytes.len().min(8)]
                ),
            ));
        }
        let u = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().expect("8 bytes"));
        let (t, count) = (u(8), u(16));
        if count != n as u64 || bytes.len() != 24 + 8 * n {
            return Err(corrupt(
                format!("{n} parameters ({} bytes)", 24 + 8 * n),
                format!("{count} parameters in {} bytes", bytes.len()),
            ));
        }
        let f: Vec<f32> = bytes[24..]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        Ok(Adam {
            m: f[..n].to_vec(),
            v: f[n..].to_vec(),
            t,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips_and_a_wrong_size_is_a_typed_error() {
        let mut a = Adam::new(3);
        let mut p = vec![1.0, -2.0, 0.5];
        a.step(&mut p, &[0.1, -0.3, 0.0], 1e-3);
        let bytes = a.to_bytes();
        assert_eq!(Adam::from_bytes(&bytes, 3, Path::new("x")).unwrap(), a);
        let e = Adam::from_bytes(&bytes, 4, Path::new("ck/adam.bin")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("ck/adam.bin") && msg.contains("4 parameters"),
            "{msg}"
        );
        assert!(Adam::from_bytes(b"nonsense", 3, Path::new("x")).is_err());
    }
}
