//! A run killed at any moment and resumed with `--resume` produces bit-identical
//! weights to a run never stopped (same seed, same thread count), on both backends; on the
//! fast backend, a run on one thread gives the same weights as on two. Tiny preset, toy env.

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use trainer::arch::ArchSpec;
use trainer::envs::{DrivingEnv, ToyLane};
use trainer::nn::init::Init;
use trainer::nn::{infer_device, to_vec, Encoder, Head};
use trainer::ppo::{Backend, PpoConfig, RunSpec, Trainer};

struct Weights(Vec<Vec<f32>>);

impl ModuleVisitor for Weights {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        self.0.push(to_vec(p.val()));
    }
}

fn weights(h: &Head) -> Vec<Vec<f32>> {
    let mut w = Weights(Vec::new());
    h.visit(&mut w);
    w.0
}

fn factory(_i: usize) -> Box<dyn DrivingEnv> {
    Box::new(ToyLane::default())
}

fn spec(config: &str, backend: Backend) -> RunSpec {
    RunSpec {
        arch: ArchSpec::tiny(),
        config: config.into(),
        ppo: PpoConfig::tiny(),
        total_steps: 4 * 128,
        seed: 11,
        threads: 2,
        map: None,
        env: "toy".into(),
        backend,
        standstill_throttle: false,
    }
}

/// The columns that must repeat exactly (everything but timing).
fn curve(t: &Trainer) -> Vec<String> {
    t.rows
        .iter()
        .map(|r| {
            format!(
                "{} {} {} {} {} {} {} {} {} {} {} {} {}",
                r.update,
                r.steps,
                r.mean_reward,
                r.mean_len,
                r.success_rate,
                r.episodes,
                r.policy_loss,
                r.value_loss,
                r.entropy,
                r.approx_kl,
                r.clip_fraction,
                r.explained_variance,
                r.lr
            )
        })
        .collect()
}

/// The curves and every weight bit of `a` and `c` are the same.
fn assert_same_run(a: &Trainer, c: &Trainer, when: &str) {
    assert_eq!(
        curve(a),
        curve(c),
        "training curves differ after resume {when}"
    );
    let (wa, wc) = (weights(&a.head), weights(&c.head));
    assert_eq!(wa.len(), wc.len());
    for (i, (x, y)) in wa.iter().zip(&wc).enumerate() {
        let xb: Vec<u32> = x.iter().map(|v| v.to_bits()).collect();
        let yb: Vec<u32> = y.iter().map(|v| v.to_bits()).collect();
        assert_eq!(xb, yb, "parameter tensor {i} differs after resume {when}");
    }
}

fn resume_matches(backend: Backend) {
    trainer::nn::set_threads(2);
    let encoder = Encoder::new(&ArchSpec::tiny(), &mut Init::new(5, &infer_device()));

    // Uninterrupted: four updates.
    let mut a = Trainer::new(spec("rel-0.5", backend), &encoder, &factory).unwrap();
    while !a.finished() {
        a.step_update();
    }
    assert_eq!(a.updates, 4);

    // Interrupted: checkpoint after update 2, then one more update that is lost (the kill).
    let dir = tempfile::tempdir().unwrap();
    let mut b = Trainer::new(spec("rel-0.5", backend), &encoder, &factory).unwrap();
    b.init_dir(dir.path()).unwrap();
    b.step_update();
    b.step_update();
    b.checkpoint(dir.path()).unwrap();
    b.step_update();
    drop(b);

    let mut c = Trainer::resume(dir.path(), &factory).unwrap();
    assert_eq!(c.updates, 2);
    while !c.finished() {
        c.step_update();
    }
    assert_same_run(&a, &c, "from update 2");
    let wa = weights(&a.head);
    // And training did change the weights (the comparison is not of two untouched nets).
    let fresh = Trainer::new(spec("rel-0.5", backend), &encoder, &factory).unwrap();
    assert_ne!(
        weights(&fresh.head),
        wa,
        "four updates left the weights unchanged"
    );
}

/// `reins train` checkpoints the untouched start (update 0, empty Adam state), so a run killed
/// before its first periodic checkpoint resumes; that resume must match too.
#[test]
fn resume_from_the_start_checkpoint_is_bit_identical() {
    trainer::nn::set_threads(2);
    let encoder = Encoder::new(&ArchSpec::tiny(), &mut Init::new(5, &infer_device()));
    let mut a = Trainer::new(spec("dyn-0.5", Backend::Fast), &encoder, &factory).unwrap();
    while !a.finished() {
        a.step_update();
    }
    let dir = tempfile::tempdir().unwrap();
    let mut b = Trainer::new(spec("dyn-0.5", Backend::Fast), &encoder, &factory).unwrap();
    b.init_dir(dir.path()).unwrap();
    b.checkpoint(dir.path()).unwrap();
    b.step_update();
    drop(b);
    let mut c = Trainer::resume(dir.path(), &factory).unwrap();
    assert_eq!(c.updates, 0);
    while !c.finished() {
        c.step_update();
    }
    assert_same_run(&a, &c, "from update 0");
}

#[test]
fn resume_names_the_missing_or_corrupt_file() {
    let dir = tempfile::tempdir().unwrap();
    let e = Trainer::resume(dir.path(), &factory)
        .err()
        .expect("an empty folder is no run")
        .to_string();
    assert!(e.contains("run.json"), "{e}");

    let encoder = Encoder::new(&ArchSpec::tiny(), &mut Init::new(5, &infer_device()));
    let mut t = Trainer::new(spec("fix-101", Backend::Fast), &encoder, &factory).unwrap();
    t.init_dir(dir.path()).unwrap();
    t.step_update();
    let ck = t.checkpoint(dir.path()).unwrap();
    std::fs::write(ck.join("state.json"), b"{").unwrap();
    let e = Trainer::resume(dir.path(), &factory)
        .err()
        .expect("corrupt state")
        .to_string();
    assert!(
        e.contains("state.json") && e.contains("invalid JSON"),
        "{e}"
    );
    let head = std::fs::read(ck.join("head.bpk")).unwrap();
    std::fs::write(ck.join("head.bpk"), b"not a burnpack").unwrap();
    let e = Trainer::resume(dir.path(), &factory)
        .err()
        .expect("corrupt head")
        .to_string();
    assert!(e.contains("head.bpk") && e.contains("policy head"), "{e}");
    std::fs::write(ck.join("head.bpk"), head).unwrap();
    std::fs::write(ck.join("adam.bin"), b"REINSAD1 but short").unwrap();
    let e = Trainer::resume(dir.path(), &factory)
        .err()
        .expect("corrupt Adam state")
        .to_string();
    assert!(e.contains("adam.bin"), "{e}");
}

#[test]
fn unknown_config_label_is_named() {
    let encoder = Encoder::new(&ArchSpec::tiny(), &mut Init::new(5, &infer_device()));
    let e = Trainer::new(spec("rel-0.7", Backend::Fast), &encoder, &factory)
        .err()
        .expect("bad label")
        .to_string();
    assert!(e.contains("rel-0.7") && e.contains("rel-0.5"), "{e}");
}

#[test]
fn resumed_run_is_bit_identical_to_an_uninterrupted_one() {
    resume_matches(Backend::Burn);
}

#[test]
fn resumed_fast_run_is_bit_identical_to_an_uninterrupted_one() {
    resume_matches(Backend::Fast);
}

#[test]
fn a_fast_run_gives_the_same_weights_on_one_thread_and_on_two() {
    let encoder = Encoder::new(&ArchSpec::tiny(), &mut Init::new(5, &infer_device()));
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut t = Trainer::new(spec("dyn-0.5", Backend::Fast), &encoder, &factory).unwrap();
            while !t.finished() {
                t.step_update();
            }
            (weights(&t.head), curve(&t))
        })
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(
        one.1, two.1,
        "training curves differ between 1 and 2 threads"
    );
    let bits = |w: &[Vec<f32>]| -> Vec<Vec<u32>> {
        w.iter()
            .map(|t| t.iter().map(|v| v.to_bits()).collect())
            .collect()
    };
    assert_eq!(
        bits(&one.0),
        bits(&two.0),
        "weights differ between 1 and 2 threads"
    );
}
