//! `reins train` / `reins export` end to end on the tiny preset and the toy environment:
//! every action-space label trains, writes its log, curve and checkpoint; export writes a
//! policy file the runtime loads. (The CLI modules are compiled in here from src/cli/.)

#[path = "../src/cli/export.rs"]
mod export;
// train.rs calls pretrain_into; this test never calls `pretrain::run` itself.
#[allow(dead_code)]
#[path = "../src/cli/pretrain.rs"]
mod pretrain;
#[path = "../src/cli/train.rs"]
mod train;

use std::path::Path;

fn train_args(config: &str, out: &Path, steps: u64) -> train::Args {
    train::Args {
        config: Some(config.into()),
        preset: "tiny".into(),
        steps: Some(steps),
        seed: 3,
        map: None,
        threads: 2,
        backend: "fast".into(),
        encoder: None,
        env: "toy".into(),
        routes: "paper".into(),
        reward_scale: None,
        ent_coef: None,
        out: Some(out.to_path_buf()),
        resume: None,
        standstill_throttle: false,
        quiet: true,
    }
}

/// A quick export of `run` into `out` (int16 activations, GPTQ, as `reins export` defaults).
fn export_args(run: &Path, out: &Path) -> export::Args {
    export::Args {
        run: run.to_path_buf(),
        out: out.to_path_buf(),
        calib_steps: 1000,
        holdout_steps: 200,
        max_episode_steps: 100,
        activations: export::Activations::Int16,
        rounding: export::WeightRounding::Gptq,
    }
}

#[test]
fn every_label_trains_on_the_tiny_preset() {
    for c in runtime::actions::ActionConfig::ALL {
        let d = tempfile::tempdir().unwrap();
        let code = train::run(train_args(c.label(), d.path(), 512)).unwrap();
        assert_eq!(code, std::process::ExitCode::SUCCESS, "{}", c.label());
        let csv = std::fs::read_to_string(d.path().join("train.csv")).unwrap();
        assert_eq!(
            csv.lines().count(),
            1 + 4,
            "{}: header + 4 updates\n{csv}",
            c.label()
        );
        assert!(d.path().join("reward.png").is_file(), "{}", c.label());
        assert!(
            trainer::checkpoint::latest(d.path()).is_ok(),
            "{}",
            c.label()
        );
        for f in ["encoder.bpk", "ae_loss.csv", "ae_loss.png", "recon.png"] {
            assert!(
                d.path().join("pretrain").join(f).is_file(),
                "{}: pretrain/{f}",
                c.label()
            );
        }
    }
}

#[test]
fn rerunning_into_a_used_folder_is_refused_and_resume_finishes_it() {
    let d = tempfile::tempdir().unwrap();
    train::run(train_args("dyn-0.5", d.path(), 256)).unwrap();
    let e = train::run(train_args("dyn-0.5", d.path(), 256))
        .unwrap_err()
        .to_string();
    assert!(e.contains("--resume"), "{e}");
    // A finished run resumes to the same end without training further.
    let mut a = train_args("dyn-0.5", d.path(), 256);
    a.config = None;
    a.out = None;
    a.resume = Some(d.path().to_path_buf());
    train::run(a).unwrap();
    let csv = std::fs::read_to_string(d.path().join("train.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2, "{csv}");
}

#[test]
fn export_writes_a_policy_file_the_runtime_loads() {
    let d = tempfile::tempdir().unwrap();
    train::run(train_args("rel-0.5", d.path(), 256)).unwrap();
    let out = d.path().join("p.rpol");
    // The exit code reflects the >= 99 % agreement target, which a barely trained tiny
    // network need not meet; the file must be written and load either way.
    let args = |run: &Path| export_args(run, &out);
    let code = export::run(args(d.path())).unwrap();
    // 3 (written, below target) is not 2, which every command's errors exit with.
    assert!(
        code == std::process::ExitCode::SUCCESS || code == std::process::ExitCode::from(3),
        "{code:?}"
    );
    let bytes = std::fs::read(&out).unwrap();
    // The default: int16 activations (the frame stays int8).
    let pf = model_format::PolicyFile::parse(&bytes).unwrap();
    let io = pf.header.io;
    assert_eq!(
        pf.tensors()[io.latent as usize].dtype,
        model_format::DType::I16
    );
    assert_eq!(
        pf.tensors()[io.frame as usize].dtype,
        model_format::DType::I8
    );
    let n = runtime::Policy::arena_bytes(&bytes).expect("valid policy file");
    let mut arena = vec![0u8; n];
    let p = runtime::Policy::new(&bytes, &mut arena).expect("runtime loads the exported file");
    assert_eq!(p.config(), runtime::actions::ActionConfig::Rel05);
    // An error (here: no run there) is an error, not a written file with a low agreement.
    std::fs::remove_file(&out).unwrap();
    assert!(export::run(args(&d.path().join("nowhere"))).is_err());
    assert!(!out.exists());
}

#[test]
fn the_standstill_rule_goes_from_train_through_export_into_the_runtime() {
    let d = tempfile::tempdir().unwrap();
    let mut a = train_args("rel-0.5", d.path(), 256);
    a.standstill_throttle = true;
    train::run(a).unwrap();
    let spec = std::fs::read_to_string(d.path().join("run.json")).unwrap();
    assert!(spec.contains("\"standstill_throttle\": true"), "{spec}");
    let out = d.path().join("p.rpol");
    let code = export::run(export_args(d.path(), &out)).unwrap();
    assert_ne!(code, std::process::ExitCode::from(2));
    let bytes = std::fs::read(&out).unwrap();
    let pf = model_format::PolicyFile::parse(&bytes).unwrap();
    assert_ne!(
        pf.header.observation.features & model_format::obs_features::STANDSTILL_THROTTLE,
        0
    );
    let mut arena = vec![0u8; runtime::Policy::arena_bytes(&bytes).unwrap()];
    let mut p = runtime::Policy::new(&bytes, &mut arena).unwrap();
    assert!(p.standstill_rule());
    // At rest every coasting action is masked and the car drives; moving, coasting is valid.
    let frame = [0u8; runtime::FRAME_BYTES];
    let d0 = p.step(&frame, &[0.0; 5]);
    assert!(d0.throttle > 0.0, "{d0:?}");
    assert!(
        d0.mask.as_slice().iter().step_by(2).all(|v| !v),
        "{:?}",
        d0.mask
    );
    let d1 = p.step(&frame, &[0.2, 0.3, 0.0, 0.0, 0.0]);
    assert!(
        d1.mask.as_slice().iter().step_by(2).any(|v| *v),
        "{:?}",
        d1.mask
    );
}
