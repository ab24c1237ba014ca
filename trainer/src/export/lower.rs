//! Lowers a calibrated [`FloatNet`] to the integer op graph of a policy file: walks the
//! network's [`topology::steps`] through [`Graph`], then, for int16 activations, proves
//! every accumulator safe (see `graph`'s module doc) and lowers again with fewer codes where
//! it is not.

use std::collections::BTreeMap;

use model_format::owned::OwnedOp;
use model_format::{DType, Op, TensorId, MAX_CONCAT};

use super::float_net::{Dense, FloatNet};
use super::gptq::Rounded;
use super::graph::{Graph, GraphIo, Ranges, ACC_LIMIT, QMAX16, SCALAR_Q, SCALAR_Q16};
use super::quant::{quantize_multiplier, QParams};
use super::topology::{self, Site, Step};
use super::ExportError;

/// A weighted op whose accumulator could overflow: its output's name, its input's site (the
/// tensor to narrow; `None` if it has no calibrated range) and the factor its worst channel
/// exceeds the limit by (< 1).
struct Risk {
    layer: String,
    input: Option<Site>,
    factor: f64,
}

impl Graph<'_> {
    /// Weighted ops whose i32 accumulator could overflow (empty for int8 graphs).
    fn overflow_risks(&self) -> Vec<Risk> {
        let mut out = Vec::new();
        for op in &self.ops {
            let Some((input, output, params, channel_minor)) = op.weighted() else {
                continue;
            };
            if self.tensors[input as usize].dtype != DType::I16 {
                continue;
            }
            let channels = params.channels();
            let per = params.weights.len() / channels.max(1);
            let mut worst = 0f64;
            for c in 0..channels {
                let at = |i: usize| {
                    if channel_minor {
                        i * channels + c
                    } else {
                        c * per + i
                    }
                };
                let sum_w: i64 = (0..per)
                    .map(|i| (params.weights[at(i)] as i8 as i64).abs())
                    .sum();
                let bias = params.bias_of(c);
                let acc = (bias as i64).abs() as f64 + (self.bound[input as usize] * sum_w) as f64;
                worst = worst.max(acc);
            }
            if worst >= ACC_LIMIT {
                out.push(Risk {
                    layer: self.names[output as usize]
                        .map(|s| s.to_string())
                        .unwrap_or_else(|| format!("t{output} (int32 output)")),
                    input: self.names[input as usize],
                    factor: ACC_LIMIT / worst,
                });
            }
        }
        out
    }
}

/// Block-diagonal form of the five scalar MLP layers: `parts[k]` maps group `k` of the input.
pub fn block_diag(parts: &[Dense]) -> Dense {
    let (inp, out) = (
        parts.iter().map(|p| p.inp).sum(),
        parts.iter().map(|p| p.out).sum(),
    );
    let mut w = vec![0f32; inp * out];
    let mut b = Vec::with_capacity(out);
    let (mut r0, mut c0) = (0, 0);
    for p in parts {
        for r in 0..p.out {
            w[(r0 + r) * inp + c0..(r0 + r) * inp + c0 + p.inp]
                .copy_from_slice(&p.w[r * p.inp..(r + 1) * p.inp]);
        }
        b.extend_from_slice(&p.b);
        r0 += p.out;
        c0 += p.inp;
    }
    Dense { out, inp, w, b }
}

/// Lowers `net` with calibrated `ranges` to tensors and ops with `act` activations (int8 or
/// int16). For int16, lowers again with less code range for each tensor that could overflow
/// a consumer's accumulator, until none can (a few rounds at most: each shrinks the tensor
/// past what its worst consumer needs).
///
/// `rounded` holds weights already on the int8 grid (GPTQ, [`super::gptq`]); layers not in
/// it round to nearest. A site without a calibrated range is [`ExportError::NoRange`].
pub fn lower<'r>(
    net: &FloatNet,
    ranges: Ranges,
    act: DType,
    rounded: &'r Rounded,
) -> Result<(Graph<'r>, GraphIo), ExportError> {
    let mut qmax: BTreeMap<Site, i32> = BTreeMap::new();
    for _ in 0..16 {
        let (g, io) = lower_once(net, ranges.clone(), act, qmax.clone(), rounded)?;
        let risks = g.overflow_risks();
        if risks.is_empty() {
            return Ok((g, io));
        }
        // Each input once per round, by its worst consumer (a tensor feeding two risky
        // layers must not shrink twice).
        let mut worst: BTreeMap<Site, (f64, String)> = BTreeMap::new();
        for r in risks {
            let Some(input) = r.input else {
                return Err(ExportError::AccumulatorOverflow {
                    layer: r.layer,
                    input: "an input without a calibrated range".into(),
                });
            };
            let e = worst.entry(input).or_insert((1.0, String::new()));
            if r.factor < e.0 {
                *e = (r.factor, r.layer);
            }
        }
        for (site, (factor, layer)) in worst {
            let m = qmax.entry(site).or_insert(QMAX16);
            if *m <= 1 {
                return Err(ExportError::AccumulatorOverflow {
                    layer,
                    input: site.to_string(),
                });
            }
            *m = ((*m as f64 * factor * 0.98) as i32).clamp(1, *m - 1);
            tracing::info!(
                "int16 tensor {site}: codes narrowed to +-{} so that {layer}'s accumulator \
                 cannot overflow",
                *m
            );
        }
    }
    let (g, io) = lower_once(net, ranges, act, qmax, rounded)?;
    match g.overflow_risks().into_iter().next() {
        None => Ok((g, io)),
        Some(r) => Err(ExportError::AccumulatorOverflow {
            layer: r.layer,
            input: r.input.map(|s| s.to_string()).unwrap_or_default(),
        }),
    }
}

/// One lowering of every step of `net`'s topology.
fn lower_once<'r>(
    net: &FloatNet,
    ranges: Ranges,
    act: DType,
    qmax: BTreeMap<Site, i32>,
    rounded: &'r Rounded,
) -> Result<(Graph<'r>, GraphIo), ExportError> {
    let mut g = Graph {
        tensors: Vec::new(),
        q: Vec::new(),
        ops: Vec::new(),
        ranges,
        act,
        qmax,
        names: Vec::new(),
        bound: Vec::new(),
        rounded,
    };
    let [h, w, c] = net.arch.frame.map(|d| d as usize);
    let frame = g.tensor(
        &[h, w, c],
        DType::I8,
        QParams {
            scale: 1.0 / 255.0,
            zero_point: -128,
        },
    );
    // Tensor ids by site, in creation order (the file's order).
    let mut t: BTreeMap<Site, TensorId> = BTreeMap::from([(Site::Frame, frame)]);
    let mut encoder_ops = 0;
    for step in topology::steps(&net.arch) {
        match step {
            Step::Conv {
                input,
                output,
                relu,
                one_d,
            } => {
                let id = g.conv(net.conv(output), t[&input], output, relu, one_d)?;
                t.insert(output, id);
            }
            Step::HSwish { input, output } => {
                let id = g.hswish(t[&input], output)?;
                t.insert(output, id);
            }
            Step::Add { a, b, output } => {
                let id = g.add(t[&a], t[&b], output)?;
                t.insert(output, id);
            }
            Step::Dense {
                input,
                output,
                relu,
            } => {
                let id = g.fc(net.dense(output), t[&input], output, relu)?;
                t.insert(output, id);
            }
            Step::History => {
                encoder_ops = g.ops.len() as u16;
                let latent = t[&Site::Latent];
                let ql = g.q[latent as usize];
                let dims = [net.arch.stack as usize, net.arch.latent as usize];
                let history = g.act_tensor(&dims, ql, Site::Latent);
                // The history holds copies of the latent's codes.
                g.bound[history as usize] = g.bound[latent as usize];
                t.insert(Site::History, history);
            }
            Step::Pool { input } => {
                let src = t[&input];
                let qp = g.range(Site::Pool)?;
                let pool = g.act_tensor(&[net.arch.temporal_out() as usize], qp, Site::Pool);
                let steps = g.dims(src)[0];
                let (multiplier, shift) = quantize_multiplier(
                    g.q[src as usize].scale as f64 / (qp.scale as f64 * steps as f64),
                );
                g.ops.push(OwnedOp::Plain(Op::AvgPool {
                    input: src,
                    output: pool,
                    multiplier,
                    shift,
                }));
                g.rescaled(pool, &[src]);
                t.insert(Site::Pool, pool);
            }
            Step::ScalarMlps => {
                let scalars = scalar_input(&mut g);
                t.insert(Site::Scalars, scalars);
                let hidden = block_diag(&net.scalar_hidden);
                let sh = g.fc(&hidden, scalars, Site::ScalarHidden, true)?;
                let out = block_diag(&net.scalar_out);
                let so = g.fc(&out, sh, Site::ScalarOut, true)?;
                t.insert(Site::ScalarHidden, sh);
                t.insert(Site::ScalarOut, so);
            }
            Step::Concat { inputs: parts } => {
                let qc = g.range(Site::Concat)?;
                let cat = g.act_tensor(&[net.fusion.inp], qc, Site::Concat);
                let mut inputs = [0; MAX_CONCAT];
                let mut multipliers = [0; MAX_CONCAT];
                let mut shifts = [0; MAX_CONCAT];
                for (k, part) in parts.iter().enumerate() {
                    let src = t[part];
                    inputs[k] = src;
                    (multipliers[k], shifts[k]) =
                        quantize_multiplier(g.q[src as usize].scale as f64 / qc.scale as f64);
                }
                g.ops.push(OwnedOp::Plain(Op::Concat {
                    inputs,
                    count: parts.len() as u8,
                    output: cat,
                    multipliers,
                    shifts,
                }));
                g.rescaled(cat, &inputs[..parts.len()]);
                t.insert(Site::Concat, cat);
            }
        }
    }
    let io = GraphIo {
        frame,
        latent: t[&Site::Latent],
        history: t[&Site::History],
        scalars: t[&Site::Scalars],
        logits: t[&Site::Logits],
        value: t[&Site::Value],
        encoder_ops,
    };
    Ok((g, io))
}

/// The scalars' input tensor. Their quantization is fixed, not calibrated: SPEC §2 puts them
/// in [-1, 1]. For int16 that is +-qmax (32767 unless a bias needed a coarser scale); the
/// runtime quantizes them and clamps to the whole int16 range.
fn scalar_input(g: &mut Graph<'_>) -> TensorId {
    if g.act == DType::I16 {
        let q = QParams {
            scale: SCALAR_Q16.scale * QMAX16 as f32 / g.qmax_of(Site::Scalars) as f32,
            zero_point: 0,
        };
        let t = g.tensor(&[5], DType::I16, q);
        g.names[t as usize] = Some(Site::Scalars);
        t
    } else {
        g.tensor(&[5], DType::I8, SCALAR_Q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arch::ArchSpec;

    /// A network and a calibration that disagree on a tensor fail loudly, naming it.
    #[test]
    fn a_missing_calibrated_range_is_an_error_naming_the_site() {
        let net = FloatNet::random(&ArchSpec::tiny(), 3).with_actions(9);
        let mut ranges: Ranges = topology::steps(&net.arch)
            .iter()
            .flat_map(|s| match *s {
                Step::Conv { output, .. }
                | Step::HSwish { output, .. }
                | Step::Add { output, .. }
                | Step::Dense { output, .. } => vec![output],
                Step::ScalarMlps => vec![Site::ScalarHidden, Site::ScalarOut],
                Step::Pool { .. } => vec![Site::Pool],
                Step::Concat { .. } => vec![Site::Concat],
                Step::History => vec![],
            })
            .map(|s| (s, (-1.0, 1.0)))
            .collect();
        let none = Rounded::new();
        assert!(lower(&net, ranges.clone(), DType::I8, &none).is_ok());
        ranges.remove(&Site::Temporal(0));
        match lower(&net, ranges, DType::I8, &none) {
            Err(e @ ExportError::NoRange { site }) => {
                assert_eq!(site, Site::Temporal(0));
                assert!(e.to_string().contains("tensor t0"), "{e}");
            }
            Err(e) => panic!("wrong error: {e}"),
            Ok(_) => panic!("lowered without t0's range"),
        }
    }
}
