//! Env steps per second on Town07 (BEV frame and reward included), and the
//! frame alone. `cargo bench -p sim --bench sim_step`. Needs ../shared/maps
//! (or $REINS_SHARED): without Town07 it panics, saying where it looked.
use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use sim::{driver::PurePursuit, Env, EnvConfig, Map, RouteSet, VehicleParams};

fn town07() -> Arc<Map> {
    Arc::new(
        sim::maps::load("town07").unwrap_or_else(|e| panic!("the sim bench runs on Town07: {e}")),
    )
}

fn bench(c: &mut Criterion) {
    let map = town07();
    let routes = RouteSet::default_for(&map).unwrap();
    let route = routes.get("A").unwrap().clone();
    let mut g = c.benchmark_group("town07");
    g.throughput(Throughput::Elements(1));
    let mut env = Env::new(map.clone(), VehicleParams::default(), EnvConfig::default());
    let driver = PurePursuit::new(&route);
    env.reset(&route, 0);
    g.bench_function("env_step_with_driver", |b| {
        b.iter(|| {
            let s = env.step(driver.command(&env));
            if s.done.is_some() {
                env.reset(&route, 0);
            }
            s.reward.total
        })
    });
    let mut frame = sim::bev::blank_frame();
    let p = route.start;
    g.bench_function("bev_raster_fast", |b| {
        b.iter(|| sim::bev::render_raster(map.raster(), [p.x, p.y], 0.0, p.yaw, &mut frame))
    });
    g.bench_function("bev_raster_reference", |b| {
        b.iter(|| {
            sim::bev::render_raster_reference(map.raster(), [p.x, p.y], 0.0, p.yaw, &mut frame)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
