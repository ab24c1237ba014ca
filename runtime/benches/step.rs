//! `Policy::step` on the paper preset as the exporter writes it
//! (`fixtures/embedded/paper-rel-0.5*.rpol`, random weights, int8 and int16 activations) and
//! on the tiny test graph, with the fast kernels on every path this CPU has and the
//! reference ones: `cargo bench -p runtime --bench step`. For the p50/p99/max
//! distribution `reins bench --json` reports, see trainer's `cli/bench_runtime.rs`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use runtime::actions::ActionConfig;
use runtime::{KernelPath, Kernels, Policy, FRAME_BYTES};

fn step(c: &mut Criterion) {
    for (name, file) in [
        (
            "step paper int8",
            include_bytes!("../../fixtures/embedded/paper-rel-0.5-int8.rpol").to_vec(),
        ),
        (
            "step paper int16",
            include_bytes!("../../fixtures/embedded/paper-rel-0.5.rpol").to_vec(),
        ),
        ("step tiny", testgraph::tiny(ActionConfig::Rel05, 1)),
    ] {
        let mut arena = vec![0u8; Policy::arena_bytes(&file).unwrap()];
        let mut p = Policy::new(&file, &mut arena).unwrap();
        let macs = p.file().header.macs_per_step;
        let mut g = c.benchmark_group(name);
        g.throughput(Throughput::Elements(macs));
        let frame = [77u8; FRAME_BYTES];
        let scalars = [0.1, 0.5, -0.2, 0.3, 0.05];
        let detected = p.kernel_path();
        for path in KernelPath::ALL.into_iter().filter(|k| k.is_available()) {
            p.set_kernel_path(path).expect("an available path");
            g.bench_function(format!("fast {path}"), |b| {
                b.iter(|| p.step(&frame, &scalars))
            });
        }
        p.set_kernel_path(detected).expect("the detected path");
        p.set_kernels(Kernels::Reference);
        g.sample_size(10);
        g.bench_function("reference", |b| b.iter(|| p.step(&frame, &scalars)));
        p.set_kernels(Kernels::Fast);
        g.finish();
    }
}

criterion_group!(benches, step);
criterion_main!(benches);
