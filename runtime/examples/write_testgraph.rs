//! Writes a random-weight test policy file (see the `testgraph` crate, runtime/testgraph):
//! `cargo run -p runtime --example write_testgraph -- tiny|paper|tiny16|paper16 CONFIG OUT.rpol [SEED]`
//! (`*16`: int16 activations).
//! The paper-like file stands in for the exporter's paper-architecture file in timings.

use runtime::actions::ActionConfig;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: write_testgraph tiny|paper|tiny16|paper16 CONFIG OUT.rpol [SEED]");
        std::process::exit(2);
    }
    let Some(config) = ActionConfig::from_label(&args[2]) else {
        eprintln!("unknown configuration {}", args[2]);
        std::process::exit(2);
    };
    let seed = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1);
    let bytes = match args[1].as_str() {
        "tiny" => testgraph::tiny(config, seed),
        "paper" => testgraph::paper_like(config, seed),
        "tiny16" => testgraph::tiny_i16(config, seed),
        "paper16" => testgraph::paper_like_i16(config, seed),
        other => {
            eprintln!("unknown graph {other} (tiny, paper, tiny16 or paper16)");
            std::process::exit(2);
        }
    };
    let file = model_format::PolicyFile::parse(&bytes).expect("test graphs validate");
    std::fs::write(&args[3], &bytes).unwrap_or_else(|e| panic!("{}: {e}", args[3]));
    println!(
        "{}: {} bytes, arena {} bytes, {} MACs per step, {} ops",
        args[3],
        bytes.len(),
        file.header.arena_bytes,
        file.header.macs_per_step,
        file.header.op_count
    );
}
