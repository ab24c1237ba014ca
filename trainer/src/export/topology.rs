//! The policy network's layer structure (SPEC §3), written once.
//!
//! [`Site`] names every tensor the exporter measures or quantizes: calibration ranges, GPTQ's
//! rounded weights and the lowering's tensors are keyed by it (a weighted layer by the tensor it
//! writes). [`steps`] lists the network as a sequence of [`Step`]s from an [`ArchSpec`]; the
//! float reference (`FloatNet::encode_probed`, `head_probed`), the integer lowering
//! (`graph::lower`) and GPTQ's layer visitor (`gptq::for_each_layer`) each interpret that one
//! list, so they cannot disagree on which tensor feeds which layer.

use std::fmt;

use crate::arch::ArchSpec;

/// A part of inverted-residual block `i`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Part {
    /// The linear expansion conv's output, before its hard-swish table.
    ExpandPre,
    /// The expansion's activated output.
    Expand,
    /// The linear depthwise conv's output, before its hard-swish table.
    DwPre,
    /// The depthwise stage's activated output.
    Dw,
    /// The linear projection.
    Project,
    /// The residual sum (blocks that keep stride 1 and channels).
    Add,
}

/// A tensor of the network, in graph order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Site {
    /// The u8 BEV frame, as `[0, 1]` floats.
    Frame,
    Stem,
    Block(u8, Part),
    /// The encoder's output: one frame's latent.
    Latent,
    /// The last `stack` latents, oldest first (`[T, C]`).
    History,
    /// Conv1D layer `i` over the history.
    Temporal(u8),
    /// The temporal mean.
    Pool,
    /// The five scalars (SPEC §2).
    Scalars,
    /// The five per-scalar MLPs' hidden layers, concatenated.
    ScalarHidden,
    /// Their outputs, concatenated.
    ScalarOut,
    ScalarFusion,
    /// `[Pool, ScalarFusion]`.
    Concat,
    /// The features shared by the policy and value heads.
    Features,
    /// Policy hidden layer `i`.
    Pi(u8),
    Logits,
    /// Value hidden layer `i`.
    Vf(u8),
    Value,
}

impl Site {
    /// Written as int32 by the lowering (the logits and the value are read, not consumed).
    pub fn is_int32(self) -> bool {
        matches!(self, Site::Logits | Site::Value)
    }
}

impl fmt::Display for Site {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Site::Frame => f.write_str("frame"),
            Site::Stem => f.write_str("stem"),
            Site::Block(i, p) => {
                let p = match p {
                    Part::ExpandPre => "expand.pre",
                    Part::Expand => "expand",
                    Part::DwPre => "dw.pre",
                    Part::Dw => "dw",
                    Part::Project => "project",
                    Part::Add => "add",
                };
                write!(f, "b{i}.{p}")
            }
            Site::Latent => f.write_str("latent"),
            Site::History => f.write_str("history"),
            Site::Temporal(i) => write!(f, "t{i}"),
            Site::Pool => f.write_str("pool"),
            Site::Scalars => f.write_str("scalars"),
            Site::ScalarHidden => f.write_str("scalar_hidden"),
            Site::ScalarOut => f.write_str("scalar_out"),
            Site::ScalarFusion => f.write_str("scalar_fusion"),
            Site::Concat => f.write_str("concat"),
            Site::Features => f.write_str("features"),
            Site::Pi(i) => write!(f, "pi{i}"),
            Site::Logits => f.write_str("logits"),
            Site::Vf(i) => write!(f, "vf{i}"),
            Site::Value => f.write_str("value"),
        }
    }
}

/// One layer of the network. A weighted step's weights are those of the layer that writes
/// `output` (`FloatNet::conv`, `FloatNet::dense`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// A convolution, ReLU fused or linear; `one_d`: Conv1D over `[T, C]`.
    Conv {
        input: Site,
        output: Site,
        relu: bool,
        one_d: bool,
    },
    /// Hard-swish, elementwise (a lookup table in the integer graph).
    HSwish { input: Site, output: Site },
    /// Elementwise sum (the residual).
    Add { a: Site, b: Site, output: Site },
    /// Fully connected, ReLU fused or linear.
    Dense {
        input: Site,
        output: Site,
        relu: bool,
    },
    /// The frame stack: the latent joins [`Site::History`]. Ends the encoder.
    History,
    /// The temporal mean of `input` into [`Site::Pool`].
    Pool { input: Site },
    /// The five per-scalar MLPs, [`Site::Scalars`] -> [`Site::ScalarHidden`] (ReLU) ->
    /// [`Site::ScalarOut`] (ReLU); two block-diagonal layers in the integer graph.
    ScalarMlps,
    /// `[Pool, ScalarFusion]` into [`Site::Concat`].
    Concat { inputs: [Site; 2] },
}

/// Every layer of the network of `arch`, in the order the graph runs them.
pub fn steps(arch: &ArchSpec) -> Vec<Step> {
    let mut s = Vec::new();
    let conv = |input, output, relu| Step::Conv {
        input,
        output,
        relu,
        one_d: false,
    };
    s.push(conv(Site::Frame, Site::Stem, true));
    let mut x = Site::Stem;
    for (i, blk) in arch.block_shapes().iter().enumerate() {
        let i = i as u8;
        let input = x;
        // A hard-swish stage is a linear conv and a table, so the conv's output (`.pre`) is
        // its own calibrated tensor.
        let mut stage = |x: Site, pre: Part, out: Part| {
            let out = Site::Block(i, out);
            if blk.hswish {
                let pre = Site::Block(i, pre);
                s.push(conv(x, pre, false));
                s.push(Step::HSwish {
                    input: pre,
                    output: out,
                });
            } else {
                s.push(conv(x, out, true));
            }
            out
        };
        if blk.expand.is_some() {
            x = stage(x, Part::ExpandPre, Part::Expand);
        }
        x = stage(x, Part::DwPre, Part::Dw);
        let project = Site::Block(i, Part::Project);
        s.push(conv(x, project, false));
        x = project;
        if blk.residual {
            let add = Site::Block(i, Part::Add);
            s.push(Step::Add {
                a: project,
                b: input,
                output: add,
            });
            x = add;
        }
    }
    let dense = |input, output, relu| Step::Dense {
        input,
        output,
        relu,
    };
    s.push(dense(x, Site::Latent, true));
    s.push(Step::History);
    let mut t = Site::History;
    for i in 0..arch.temporal.len() as u8 {
        s.push(Step::Conv {
            input: t,
            output: Site::Temporal(i),
            relu: true,
            one_d: true,
        });
        t = Site::Temporal(i);
    }
    s.push(Step::Pool { input: t });
    s.push(Step::ScalarMlps);
    s.push(dense(Site::ScalarOut, Site::ScalarFusion, true));
    s.push(Step::Concat {
        inputs: [Site::Pool, Site::ScalarFusion],
    });
    s.push(dense(Site::Concat, Site::Features, true));
    let mut head = |hidden: usize, layer: fn(u8) -> Site, out: Site| {
        let mut p = Site::Features;
        for i in 0..hidden as u8 {
            s.push(dense(p, layer(i), true));
            p = layer(i);
        }
        s.push(dense(p, out, false));
    };
    head(arch.pi_hidden.len(), Site::Pi, Site::Logits);
    head(arch.vf_hidden.len(), Site::Vf, Site::Value);
    s
}

/// The steps of `arch`'s encoder (frame to latent) and of its head (history to value), the
/// frame stack between them left to the caller.
pub fn split(arch: &ArchSpec) -> (Vec<Step>, Vec<Step>) {
    let mut all = steps(arch);
    let at = all
        .iter()
        .position(|s| *s == Step::History)
        .expect("steps() always has the frame stack");
    let head = all.split_off(at + 1);
    all.pop();
    (all, head)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_site_is_written_once_and_read_after_it_is_written() {
        for arch in [ArchSpec::paper(), ArchSpec::small(), ArchSpec::tiny()] {
            let mut written = vec![Site::Frame, Site::Scalars];
            let check_read = |s: Site, written: &[Site]| {
                assert!(
                    written.contains(&s),
                    "{}: {s} read before written",
                    arch.preset
                )
            };
            for step in steps(&arch) {
                let (reads, out): (Vec<Site>, Vec<Site>) = match step {
                    Step::Conv { input, output, .. }
                    | Step::HSwish { input, output }
                    | Step::Dense { input, output, .. } => (vec![input], vec![output]),
                    Step::Add { a, b, output } => (vec![a, b], vec![output]),
                    Step::History => (vec![Site::Latent], vec![Site::History]),
                    Step::Pool { input } => (vec![input], vec![Site::Pool]),
                    Step::ScalarMlps => (
                        vec![Site::Scalars],
                        vec![Site::ScalarHidden, Site::ScalarOut],
                    ),
                    Step::Concat { inputs } => (inputs.to_vec(), vec![Site::Concat]),
                };
                for r in reads {
                    check_read(r, &written);
                }
                for o in out {
                    assert!(!written.contains(&o), "{}: {o} written twice", arch.preset);
                    written.push(o);
                }
            }
            assert!(written.contains(&Site::Logits) && written.contains(&Site::Value));
        }
    }

    #[test]
    fn names_are_the_graph_names() {
        assert_eq!(Site::Block(3, Part::DwPre).to_string(), "b3.dw.pre");
        assert_eq!(Site::Block(0, Part::Add).to_string(), "b0.add");
        assert_eq!(Site::Temporal(1).to_string(), "t1");
        assert_eq!(Site::Pi(0).to_string(), "pi0");
        assert_eq!(Site::ScalarFusion.to_string(), "scalar_fusion");
    }

    #[test]
    fn the_paper_encoder_has_its_seven_blocks_and_residuals() {
        let (enc, head) = split(&ArchSpec::paper());
        let blocks = ArchSpec::paper().blocks.len() as u8;
        assert_eq!(blocks, 7);
        let projects = enc
            .iter()
            .filter(|s| {
                matches!(
                    s,
                    Step::Conv {
                        output: Site::Block(_, Part::Project),
                        ..
                    }
                )
            })
            .count();
        assert_eq!(projects, 7);
        let adds = ArchSpec::paper()
            .block_shapes()
            .iter()
            .filter(|b| b.residual)
            .count();
        assert_eq!(
            enc.iter().filter(|s| matches!(s, Step::Add { .. })).count(),
            adds
        );
        assert!(matches!(
            enc.last(),
            Some(Step::Dense {
                output: Site::Latent,
                ..
            })
        ));
        assert!(!enc.contains(&Step::History) && !head.contains(&Step::History));
        assert!(matches!(
            head.last(),
            Some(Step::Dense {
                output: Site::Value,
                ..
            })
        ));
    }
}
