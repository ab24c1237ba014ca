//! The paper's decoder (Dense -> unflatten -> 4 x ConvTranspose 3x3 s2, BN + ReLU, Sigmoid
//! last; widths scaled per preset) and the [`Autoencoder`] pair it forms with the encoder.

use super::*;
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
