//! Kernel throughput, reference vs the fast kernels on every path this CPU has (portable,
//! SSE2, AVX2 on x86_64), on the paper network's hottest shapes:
//! `cargo bench -p runtime --bench kernels`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use runtime::kernels::fast::Fast;
use runtime::kernels::{reference, ChannelQuant, ConvShape, KernelPath, OutQuant};
use testgraph::Rng;

struct Data {
    x: Vec<i8>,
    w: Vec<i8>,
    bias: Vec<u8>,
    mult: Vec<u8>,
    shift: Vec<u8>,
}

impl Data {
    fn new(n_x: usize, n_w: usize, c: usize) -> Data {
        let mut r = Rng(7);
        let mut v = |n: usize| {
            (0..n)
                .map(|_| r.range(-128, 127) as i8)
                .collect::<Vec<i8>>()
        };
        let (x, w) = (v(n_x), v(n_w));
        let bias = (0..c)
            .flat_map(|i| (i as i32 * 37 - 500).to_le_bytes())
            .collect();
        let mult = (0..c)
            .flat_map(|_| (1_500_000_000i32).to_le_bytes())
            .collect();
        let shift = vec![(-9i8) as u8; c];
        Data {
            x,
            w,
            bias,
            mult,
            shift,
        }
    }
    fn q(&self) -> ChannelQuant<'_> {
        ChannelQuant {
            bias: &self.bias,
            multiplier: &self.mult,
            shift: &self.shift,
        }
    }
}

const OQ: OutQuant = OutQuant {
    in_zp: -5,
    out_zp: 3,
    min: 3,
    max: 127,
};

fn conv_shapes() -> Vec<(&'static str, ConvShape, bool)> {
    let sq = |h, cin, cout, k, stride| ConvShape {
        h,
        w: h,
        cin,
        ho: (h + 2 * (k / 2) - k) / stride + 1,
        wo: (h + 2 * (k / 2) - k) / stride + 1,
        cout,
        kh: k,
        kw: k,
        stride,
        pad_h: k / 2,
        pad_w: k / 2,
    };
    vec![
        (
            "stem 64x64x3 -> 32x32x16 3x3 s2",
            sq(64, 3, 16, 3, 2),
            false,
        ),
        ("pointwise 16x16 24 -> 72", sq(16, 24, 72, 1, 1), false),
        ("pointwise 8x8 40 -> 200", sq(8, 40, 200, 1, 1), false),
        ("depthwise 8x8x120 3x3", sq(8, 120, 120, 3, 1), true),
        (
            "conv1d 4x512 -> 3x128 k2",
            ConvShape {
                h: 4,
                w: 1,
                cin: 512,
                ho: 3,
                wo: 1,
                cout: 128,
                kh: 2,
                kw: 1,
                stride: 1,
                pad_h: 0,
                pad_w: 0,
            },
            false,
        ),
    ]
}

fn convs(c: &mut Criterion) {
    for (name, s, dw) in conv_shapes() {
        let mut g = c.benchmark_group(name);
        let macs = if dw {
            s.out_len() * s.kh * s.kw
        } else {
            s.out_len() * s.kh * s.kw * s.cin
        };
        g.throughput(Throughput::Elements(macs as u64));
        let d = Data::new(
            s.in_len(),
            if dw {
                s.depthwise_weights()
            } else {
                s.dense_weights()
            },
            s.cout,
        );
        let mut out = vec![0i8; s.out_len()];
        g.bench_function(BenchmarkId::from_parameter("reference"), |b| {
            b.iter(|| match dw {
                true => reference::depthwise(&s, &d.x, &d.w, &d.q(), &OQ, &mut out),
                false => reference::conv(&s, &d.x, &d.w, &d.q(), &OQ, &mut out),
            })
        });
        for f in paths() {
            let id = BenchmarkId::from_parameter(format!("fast {}", f.path()));
            g.bench_function(id, |b| {
                b.iter(|| match dw {
                    true => f.depthwise(&s, &d.x, &d.w, &d.q(), &OQ, &mut out),
                    false => f.conv(&s, &d.x, &d.w, &d.q(), &OQ, &mut out),
                })
            });
        }
        g.finish();
    }
}

fn fully_connected(c: &mut Criterion) {
    let (n, cout) = (1280, 512);
    let mut g = c.benchmark_group("fc 1280 -> 512");
    g.throughput(Throughput::Elements((n * cout) as u64));
    let d = Data::new(n, n * cout, cout);
    let mut out = vec![0i8; cout];
    g.bench_function("reference", |b| {
        b.iter(|| reference::fc(n, cout, &d.x, &d.w, &d.q(), &OQ, &mut out))
    });
    for f in paths() {
        g.bench_function(format!("fast {}", f.path()), |b| {
            b.iter(|| f.fc(n, cout, &d.x, &d.w, &d.q(), &OQ, &mut out))
        });
    }
    g.finish();
}

/// The fast kernels of every path this CPU has.
fn paths() -> Vec<Fast> {
    KernelPath::ALL.into_iter().filter_map(Fast::new).collect()
}

criterion_group!(benches, convs, fully_connected);
criterion_main!(benches);
