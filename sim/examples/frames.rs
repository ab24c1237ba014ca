//! What the policy sees along a route: the reference driver drives it and
//! every `EVERY`-th frame goes into one strip picture.
//! `cargo run -p sim --release --example frames -- town07 I /tmp/I.png [EVERY]`
use std::path::Path;
use std::sync::Arc;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        eprintln!("usage: frames MAP ROUTE OUT.png [EVERY]");
        std::process::exit(2);
    }
    let every: u32 = args.get(3).and_then(|e| e.parse().ok()).unwrap_or(20);
    let run = || -> Result<(), sim::SimError> {
        let map = Arc::new(sim::maps::load(&args[0])?);
        let set = sim::RouteSet::default_for(&map)?;
        let Some(route) = set.get(&args[1]) else {
            eprintln!("no route {} on {}", args[1], args[0]);
            std::process::exit(2);
        };
        let mut env = sim::Env::new(
            map.clone(),
            sim::VehicleParams::default(),
            Default::default(),
        );
        let mut frames = Vec::new();
        sim::driver::drive_with(&mut env, route, 0, |s| {
            if s.info.steps % every == 0 && frames.len() < 16 {
                frames.push(s.obs.frame.clone());
            }
        });
        let refs: Vec<&[u8; sim::bev::FRAME_BYTES]> = frames.iter().map(|f| &**f).collect();
        let (w, h, rgb) = sim::picture::frame_strip(&refs, 2);
        sim::picture::write_png(Path::new(&args[2]), w, h, &rgb)
    };
    if let Err(e) = run() {
        eprintln!("{e}");
        std::process::exit(1);
    }
}
