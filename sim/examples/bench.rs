//! `cargo run -p sim --release --example bench -- [town07] [steps]`
use std::sync::Arc;
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let name = std::env::args().nth(1).unwrap_or_else(|| "town07".into());
    let steps: u64 = std::env::args().nth(2).map_or(Ok(300_000), |s| s.parse())?;
    let t = Instant::now();
    let map = Arc::new(sim::maps::load(&name)?);
    let load = t.elapsed();
    let sps = sim::bench::sim_steps_per_second(map, steps)?;
    println!("{name}: loaded (xodr + raster) in {load:.2?}; {sps:.0} env steps/s (one thread, BEV + reward, {steps} steps)");
    Ok(())
}
