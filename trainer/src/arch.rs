//! Network sizes: the `paper`, `small` and `tiny` presets of SPEC §3.
//!
//! One [`ArchSpec`] drives the burn training network, the plain float reference network
//! (`export::float_net`) and the int8 graph, so the three can never disagree on shapes.
//! Layout conventions everywhere outside burn: images HWC, time series `[T, C]`.

use serde::{Deserialize, Serialize};

/// An inverted-residual (MobileNetV3-style) block: optional 1x1 expansion, 3x3 depthwise,
/// linear 1x1 projection; a residual add when `stride == 1` and the channel count is kept.
/// The expansion is skipped when `expand` equals the input channels (as in MobileNetV3).
/// Squeeze-and-excite is left out: it needs a float-like gating op the integer runtime lacks.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockSpec {
    pub expand: u16,
    pub out: u16,
    pub stride: u8,
    /// Hard-swish (true) or ReLU (false) after expansion and depthwise.
    pub hswish: bool,
}

/// Every size of the policy network.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ArchSpec {
    pub preset: String,
    /// Frame height, width, channels (64, 64, 3).
    pub frame: [u16; 3],
    /// Frames in the stack (4).
    pub stack: u8,
    /// Stem: Conv2D 3x3 stride 2, BN, ReLU.
    pub stem: u16,
    pub blocks: Vec<BlockSpec>,
    /// Dense after flatten (512 in the paper), ReLU.
    pub latent: u16,
    /// Conv1D layers over the `stack` latents: (out channels, kernel), no padding, ReLU.
    pub temporal: Vec<(u16, u8)>,
    /// Each scalar's MLP: 1 -> `scalar_hidden` (ReLU) -> `scalar_out` (ReLU).
    pub scalar_hidden: u16,
    pub scalar_out: u16,
    /// The five scalar outputs concatenated -> `scalar_fusion` (ReLU).
    pub scalar_fusion: u16,
    /// concat(temporal, scalar_fusion) -> `features` (ReLU): shared by policy and value.
    pub features: u16,
    /// Hidden layers of the policy and value heads (ReLU).
    pub pi_hidden: Vec<u16>,
    pub vf_hidden: Vec<u16>,
}

/// One block's shapes as every network builds it (burn's, the float reference, the hand-written
/// pretraining kernels and the integer graph): derived from [`BlockSpec`] in one place.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockShape {
    /// Input channels.
    pub cin: usize,
    /// The expansion's channels, `None` where it is skipped (`expand == cin`).
    pub expand: Option<usize>,
    /// Channels of the depthwise stage (the expansion's, or the input's).
    pub width: usize,
    pub out: usize,
    pub stride: usize,
    pub hswish: bool,
    /// A residual add: stride 1 and the channel count kept.
    pub residual: bool,
}

fn b(expand: u16, out: u16, stride: u8, hswish: bool) -> BlockSpec {
    BlockSpec {
        expand,
        out,
        stride,
        hswish,
    }
}

impl ArchSpec {
    /// SPEC §3: stem 16 @32x32, MobileNetV3-Small-like blocks to 80 @4x4, flatten 1280,
    /// Dense 512, Conv1D 512->128 k2 and 128->128 k2, pool 128; scalars 5 x 32 -> 32;
    /// fusion 160 -> 160; SB3's default 64-64 heads.
    pub fn paper() -> ArchSpec {
        ArchSpec {
            preset: "paper".into(),
            frame: [64, 64, 3],
            stack: 4,
            stem: 16,
            blocks: vec![
                b(16, 16, 2, false),
                b(72, 24, 2, false),
                b(88, 24, 1, false),
                b(96, 40, 2, true),
                b(240, 40, 1, true),
                b(120, 48, 1, true),
                b(144, 80, 1, true),
            ],
            latent: 512,
            temporal: vec![(128, 2), (128, 2)],
            scalar_hidden: 32,
            scalar_out: 32,
            scalar_fusion: 32,
            features: 160,
            pi_hidden: vec![64, 64],
            vf_hidden: vec![64, 64],
        }
    }

    /// Same structure, fewer channels: quick runs on the default map.
    pub fn small() -> ArchSpec {
        ArchSpec {
            preset: "small".into(),
            frame: [64, 64, 3],
            stack: 4,
            stem: 8,
            blocks: vec![
                b(8, 8, 2, false),
                b(32, 16, 2, false),
                b(48, 16, 1, false),
                b(64, 24, 2, true),
                b(96, 32, 1, true),
            ],
            latent: 128,
            temporal: vec![(64, 2), (64, 2)],
            scalar_hidden: 16,
            scalar_out: 16,
            scalar_fusion: 16,
            features: 80,
            pi_hidden: vec![64, 64],
            vf_hidden: vec![64, 64],
        }
    }

    /// The smallest network with every op kind: for tests and the golden file.
    pub fn tiny() -> ArchSpec {
        ArchSpec {
            preset: "tiny".into(),
            frame: [64, 64, 3],
            stack: 4,
            stem: 4,
            blocks: vec![
                b(4, 4, 2, false),
                b(8, 8, 2, false),
                b(16, 8, 1, false),
                b(16, 8, 2, true),
            ],
            latent: 32,
            temporal: vec![(16, 2), (16, 2)],
            scalar_hidden: 4,
            scalar_out: 8,
            scalar_fusion: 8,
            features: 32,
            pi_hidden: vec![16],
            vf_hidden: vec![16],
        }
    }

    pub fn by_name(name: &str) -> Option<ArchSpec> {
        match name {
            "paper" => Some(Self::paper()),
            "small" => Some(Self::small()),
            "tiny" => Some(Self::tiny()),
            _ => None,
        }
    }

    /// Every block's [`BlockShape`], in order.
    pub fn block_shapes(&self) -> Vec<BlockShape> {
        let mut c = self.stem as usize;
        self.blocks
            .iter()
            .map(|bs| {
                let (e, out) = (bs.expand as usize, bs.out as usize);
                let shape = BlockShape {
                    cin: c,
                    expand: (e != c).then_some(e),
                    width: e,
                    out,
                    stride: bs.stride as usize,
                    hswish: bs.hswish,
                    residual: bs.stride == 1 && c == out,
                };
                c = out;
                shape
            })
            .collect()
    }

    /// Spatial size after the stem and every block (`[H, W, C]` of the encoder's last map).
    pub fn encoder_out(&self) -> [u16; 3] {
        let mut hw = self.frame[0].div_ceil(2);
        let mut c = self.stem;
        for blk in &self.blocks {
            hw = hw.div_ceil(blk.stride as u16);
            c = blk.out;
        }
        [hw, hw, c]
    }

    /// Flattened encoder output length (1280 in the paper).
    pub fn flat(&self) -> usize {
        self.encoder_out().iter().map(|d| *d as usize).product()
    }

    /// Length of the temporal sequence after every Conv1D (no padding, stride 1).
    pub fn temporal_len(&self) -> usize {
        self.temporal
            .iter()
            .fold(self.stack as usize, |t, (_, k)| t + 1 - *k as usize)
    }

    /// Channels out of the temporal head (128 in the paper).
    pub fn temporal_out(&self) -> u16 {
        self.temporal.last().map(|t| t.0).unwrap_or(self.latent)
    }

    /// A one-line summary, recorded in the policy file's provenance note.
    pub fn summary(&self) -> String {
        let blocks: Vec<String> = self
            .blocks
            .iter()
            .map(|b| {
                format!(
                    "{}>{}s{}{}",
                    b.expand,
                    b.out,
                    b.stride,
                    if b.hswish { "hs" } else { "re" }
                )
            })
            .collect();
        format!(
            "preset={} stem={} blocks=[{}] latent={} temporal={:?} scalars=5x{}-{}->{} features={} pi={:?} vf={:?}",
            self.preset,
            self.stem,
            blocks.join(","),
            self.latent,
            self.temporal,
            self.scalar_hidden,
            self.scalar_out,
            self.scalar_fusion,
            self.features,
            self.pi_hidden,
            self.vf_hidden
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_encoder_ends_at_80_by_4_by_4_and_pools_to_128() {
        let a = ArchSpec::paper();
        assert_eq!(a.encoder_out(), [4, 4, 80]);
        assert_eq!(a.flat(), 1280);
        assert_eq!(a.temporal_len(), 2);
        assert_eq!(a.temporal_out(), 128);
        assert_eq!(a.scalar_out * 5, 160);
        assert_eq!(a.temporal_out() + a.scalar_fusion, 160);
    }

    #[test]
    fn every_preset_reaches_4_by_4() {
        for a in [ArchSpec::small(), ArchSpec::tiny()] {
            assert_eq!(&a.encoder_out()[..2], &[4, 4], "{}", a.preset);
            assert!(a.temporal_len() >= 1);
        }
    }
}
