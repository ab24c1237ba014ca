//! Per-op and per-step host timing of `Policy::step` on the paper preset as the exporter
//! writes it (`fixtures/embedded/paper-rel-0.5*.rpol`, random weights): median microseconds
//! per op and per op kind, then the step's p50, p99 and their ratio over STEPS steps
//! (default 2000).
//!
//! `cargo run --release -p runtime --example step_profile [STEPS] [int8|int16|FILE.rpol] [PATH]`
//! (int8 activations by default; `int16` the exporter's default; or any policy file), on the
//! kernel path the CPU has (detected at run time: AVX-512 VNNI, AVX2 or SSE2; printed
//! first) or the one named (`avx512-vnni`, `avx2`, ...: `KernelPath::name`).
//! Other load on the machine shows up in p99 first: compare numbers taken at quiet moments.
use runtime::{Policy, FRAME_BYTES};
use std::time::Instant;

fn fixture(name: &str) -> String {
    format!("{}/../fixtures/embedded/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn main() {
    let steps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(2000)
        .max(1);
    let path = match std::env::args().nth(2).as_deref() {
        None | Some("int8") => fixture("paper-rel-0.5-int8.rpol"),
        Some("int16") => fixture("paper-rel-0.5.rpol"),
        Some(path) => path.to_string(),
    };
    let file = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let arena_bytes = Policy::arena_bytes(&file).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut arena = vec![0u8; arena_bytes];
    let mut p = Policy::new(&file, &mut arena).unwrap_or_else(|e| panic!("{path}: {e}"));
    if let Some(name) = std::env::args().nth(3) {
        let k = runtime::KernelPath::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .unwrap_or_else(|| panic!("no kernel path {name}"));
        p.set_kernel_path(k)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    println!("kernel path {}, arena {arena_bytes} bytes", p.kernel_path());
    let kinds: Vec<&'static str> = p
        .file()
        .ops()
        .map(|op| match model_format::op_name(op) {
            "Conv2d" => "Stem",
            k => k,
        })
        .collect();
    let frame = [77u8; FRAME_BYTES];
    let scalars = [0.1, 0.5, -0.2, 0.3, 0.05];
    let mut per_op: Vec<Vec<u64>> = vec![Vec::new(); 64];
    let mut total = Vec::with_capacity(steps);
    for _ in 0..steps {
        let t0 = Instant::now();
        let mut last = t0;
        p.step_observed(&frame, &scalars, |op| {
            let now = Instant::now();
            if let Some(v) = per_op.get_mut(op) {
                v.push((now - last).as_nanos() as u64);
            }
            last = now;
        });
        total.push((Instant::now() - t0).as_nanos() as u64);
    }
    let us = |ns: u64| ns as f64 / 1000.0;
    let tensors = p.file().tensors();
    let dims = |t: model_format::TensorId| {
        let d = tensors[t as usize].dims();
        d.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join("x")
    };
    let ops: Vec<_> = p.file().ops().collect();
    println!(
        "{:>4} {:<16} {:>12} {:>12} {:>9} {:>7} {:>9}",
        "op", "kind", "input", "output", "MACs", "us", "GMAC/s"
    );
    let mut by_kind: Vec<(&str, u64)> = Vec::new();
    for (i, v) in per_op.iter_mut().enumerate().filter(|(_, v)| !v.is_empty()) {
        v.sort_unstable();
        let median = v[v.len() / 2];
        let kind = kinds.get(i).copied().unwrap_or("?");
        if let Some(op) = ops.get(i) {
            let io = model_format::op_io(op);
            let macs = model_format::check_op(i as u16, op, tensors).unwrap_or(0);
            let rate = macs as f64 / median.max(1) as f64;
            println!(
                "{i:>4} {kind:<16} {:>12} {:>12} {macs:>9} {:>7.2} {rate:>9.1}",
                dims(io.inputs[0]),
                dims(io.output),
                us(median)
            );
        }
        match by_kind.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, t)) => *t += median,
            None => by_kind.push((kind, median)),
        }
    }
    println!("{path}");
    for (kind, t) in &by_kind {
        print!("{kind} {:.1} us  ", us(*t));
    }
    total.sort_unstable();
    let (p50, p99) = (total[steps / 2], total[(steps * 99 / 100).min(steps - 1)]);
    println!(
        "\nstep p50 {:.1} us, p99 {:.1} us, p99/p50 {:.2} ({steps} steps)",
        us(p50),
        us(p99),
        p99 as f64 / p50.max(1) as f64
    );
}
