//! End to end: train the `tiny` preset briefly with masked PPO on the simulator,
//! export it to an integer policy file, run that file in the fixed-rate loop with an MCAP log,
//! replay the log through a fresh runtime, and check that every decision matched.
//!
//! Everything goes through the trainer's library, the same functions `reins train`,
//! `reins export`, `reins run` and `reins replay` call. The encoder is freshly initialised
//! rather than pretrained (pretraining has its own tests and changes nothing downstream);
//! PPO, export, the loop and replay are the real ones.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use runtime::actions::ActionConfig;
use trainer::arch::ArchSpec;
use trainer::calib::run_episode;
use trainer::export::{export_policy, ProvenanceInfo};
use trainer::fixed_loop::session::{run_session, RunSpec as LoopSpec};
use trainer::fixed_loop::LoopConfig;
use trainer::mcap_log::{replay, LogReader, ReplayOptions};
use trainer::nn::init::Init;
use trainer::nn::{infer_device, to_float_net, Encoder};
use trainer::ppo::{PpoConfig, RunSpec, Trainer};

#[test]
fn train_export_run_replay_every_decision_matches() {
    let config = ActionConfig::Rel05;
    let arch = ArchSpec::tiny();
    let dev = infer_device();
    trainer::nn::set_threads(1);
    let encoder = Encoder::new(&arch, &mut Init::new(11, &dev));
    let spec = RunSpec {
        arch: arch.clone(),
        config: config.label().into(),
        ppo: PpoConfig::tiny(),
        // Two PPO updates of the tiny preset's 2 x 64-step rollouts.
        total_steps: 256,
        seed: 3,
        threads: 1,
        map: None,
        env: "sim".into(),
        backend: trainer::ppo::Backend::Fast,
        standstill_throttle: false,
    };
    let factory = trainer::envs_select::factory("sim", None).unwrap();
    let mut tr = Trainer::new(spec, &encoder, &*factory).unwrap();
    while !tr.finished() {
        tr.step_update();
    }
    assert_eq!(tr.updates, 2);

    // Calibrate on the trained policy's own rollouts, as `reins export` does.
    let net = to_float_net(&arch, &encoder, &tr.head);
    let mut env = factory(0);
    let routes = env.train_routes();
    let calib: Vec<_> = (0..4u64)
        .map(|i| run_episode(&mut *env, i as usize % routes, 100 + i, 40, &net, config).0)
        .collect();
    let prov = ProvenanceInfo {
        steps: tr.steps,
        seed: 3,
        source_revision: "e2e".into(),
        note: "tests/tests/e2e.rs".into(),
        standstill_throttle: false,
    };
    let bytes = export_policy(&net, config, &calib, &prov).unwrap();

    let dir = tempfile::tempdir().unwrap();
    let policy_path: PathBuf = dir.path().join("tiny.rpol");
    std::fs::write(&policy_path, &bytes).unwrap();
    let log = dir.path().join("run.mcap");
    let out = run_session(
        &LoopSpec {
            policy_path: policy_path.clone(),
            policy: bytes.clone(),
            map: "default".into(),
            routes: None,
            route: "B1".into(),
            cfg: LoopConfig {
                hz: 10.0,
                episodes: 2,
                max_steps: Some(30),
                realtime: false,
                seed: 0,
            },
            log: Some(log.clone()),
        },
        &AtomicBool::new(false),
        |_, _| {},
    )
    .unwrap();
    let steps: u64 = out.report.episodes.iter().map(|e| u64::from(e.steps)).sum();
    assert_eq!(out.report.episodes.len(), 2);
    assert!(steps >= 2);
    assert_eq!(out.meta.label, "rel-0.5");

    // Replay with the exported file given explicitly (its CRC must be the log's).
    let rep = replay(
        LogReader::open(&log).unwrap(),
        ReplayOptions {
            policy: Some((policy_path, bytes)),
            force: false,
        },
    )
    .unwrap();
    assert_eq!(rep.divergences.first(), None);
    assert_eq!(
        (rep.decisions, rep.matched, rep.diverged),
        (steps, steps, 0)
    );
    assert!(rep.identical());
}
