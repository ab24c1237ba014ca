//! `reins run`'s loop records what `reins replay` reproduces; Ctrl-C still leaves a
//! finished log; what replay needs round-trips bit for bit; foreign policies and foreign
//! files are refused with the numbers that show why.

use std::io::Cursor;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use runtime::actions::ActionConfig;
use trainer::arch::ArchSpec;
use trainer::fixed_loop::session::{run_session, RunSpec};
use trainer::fixed_loop::LoopConfig;
use trainer::mcap_log::read::Msg;
use trainer::mcap_log::schema::{DecisionMsg, ScalarsMsg};
use trainer::mcap_log::{replay, LogError, LogEvent, LogReader, LogWriter, ReplayOptions, RunMeta};

/// The golden policy, built in memory (so these tests do not depend on the file being fresh).
fn golden() -> (PathBuf, Vec<u8>) {
    let b = trainer::golden::golden_policy().unwrap();
    (PathBuf::from("golden.rpol"), b)
}

fn spec(log: &Path, episodes: u32, max_steps: u32) -> RunSpec {
    let (policy_path, policy) = golden();
    RunSpec {
        policy_path,
        policy,
        map: "default".into(),
        routes: None,
        route: "B4".into(),
        cfg: LoopConfig {
            hz: 10.0,
            episodes,
            max_steps: Some(max_steps),
            realtime: false,
            seed: 7,
        },
        log: Some(log.to_path_buf()),
    }
}

fn replay_file(p: &Path, opts: ReplayOptions) -> Result<trainer::mcap_log::ReplayReport, LogError> {
    replay(LogReader::open(p)?, opts)
}

#[test]
fn run_then_replay_matches_every_decision() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("a.mcap");
    let out = run_session(&spec(&log, 2, 6), &AtomicBool::new(false), |_, _| {}).unwrap();
    let steps: u32 = out.report.episodes.iter().map(|e| e.steps).sum();
    assert_eq!(out.report.episodes.len(), 2);
    assert!(out
        .report
        .episodes
        .iter()
        .all(|e| e.steps >= 1 && e.steps <= 6));
    assert_eq!(out.summary.steps, u64::from(steps));
    assert_eq!(out.summary.histogram.iter().sum::<u64>(), u64::from(steps));
    assert!(!out.report.interrupted);

    let rep = replay_file(&log, ReplayOptions::default()).unwrap();
    assert!(rep.identical(), "{:?}", rep.divergences.first());
    assert_eq!(
        (rep.decisions, rep.matched),
        (u64::from(steps), u64::from(steps))
    );
    assert_eq!(rep.episodes, 2);
    let meta = rep.meta.unwrap();
    assert_eq!((meta.route.as_str(), meta.seed, meta.hz), ("B4", 7, 10.0));
    assert_eq!(rep.summary.unwrap()["steps"], steps.to_string());
}

#[test]
fn stop_flag_ends_the_run_and_the_log_is_finished() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("stopped.mcap");
    let stop = AtomicBool::new(false);
    // Ctrl-C arrives during the third step of the first of five episodes.
    let out = run_session(&spec(&log, 5, 30), &stop, |steps, _| {
        if steps == 2 {
            stop.store(true, Ordering::Relaxed);
        }
    })
    .unwrap();
    assert!(out.report.interrupted);
    assert_eq!(out.report.episodes.len(), 1);
    assert_eq!(out.report.episodes[0].ending, "interrupted");
    assert_eq!(out.report.episodes[0].steps, 3);
    let rep = replay_file(&log, ReplayOptions::default()).unwrap();
    assert!(
        rep.cut.is_none(),
        "an interrupted run still ends with the MCAP end magic"
    );
    assert_eq!((rep.decisions, rep.diverged), (3, 0));
    assert_eq!(rep.summary.unwrap()["interrupted"], "true");
}

#[test]
fn replay_needs_the_logs_policy_unless_forced() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("a.mcap");
    run_session(&spec(&log, 1, 4), &AtomicBool::new(false), |_, _| {}).unwrap();
    let other = trainer::golden::policy_for(&ArchSpec::tiny(), ActionConfig::Rel05, 99).unwrap();
    let other_crc = model_format::PolicyFile::parse(&other).unwrap().crc;
    let golden_crc = model_format::PolicyFile::parse(&golden().1).unwrap().crc;
    let opts = |force| ReplayOptions {
        policy: Some((PathBuf::from("other.rpol"), other.clone())),
        force,
    };
    match replay_file(&log, opts(false)) {
        Err(e @ LogError::ForeignPolicy { .. }) => {
            let text = e.to_string();
            assert!(text.contains(&format!("{golden_crc:#010x}")), "{text}");
            assert!(text.contains(&format!("{other_crc:#010x}")), "{text}");
            assert!(text.contains("other.rpol"), "{text}");
        }
        r => panic!("expected ForeignPolicy, got {:?}", r.map(|r| r.decisions)),
    }
    // Forced: other random weights give other logits from the first step on.
    let rep = replay_file(&log, opts(true)).unwrap();
    assert!(rep.forced);
    assert_eq!(rep.decisions, 4);
    assert_eq!(rep.divergences[0].step, 0);
}

#[test]
fn not_mcap_is_corrupt_and_empty_is_cut_before_metadata() {
    let junk = b"this is not an MCAP file at all, just some bytes".to_vec();
    let r = replay(
        LogReader::new(Path::new("junk"), Cursor::new(junk)),
        ReplayOptions::default(),
    );
    assert!(matches!(r, Err(LogError::Corrupt { .. })), "{:?}", r.err());
    let r = replay(
        LogReader::new(Path::new("empty"), Cursor::new(Vec::new())),
        ReplayOptions::default(),
    );
    assert!(
        matches!(r, Err(LogError::Truncated { offset: 0, .. })),
        "{:?}",
        r.err()
    );
}

#[test]
fn frames_and_float_bits_round_trip_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("rt.mcap");
    let (_, policy) = golden();
    let meta = RunMeta {
        policy_crc: model_format::PolicyFile::parse(&policy).unwrap().crc,
        policy_len: policy.len() as u32,
        label: "rel-0.5".into(),
        map: "default".into(),
        route: "B4".into(),
        seed: u64::MAX,
        hz: 12.5,
        episodes: 1,
        max_steps: None,
        realtime: true,
        reins_version: "test".into(),
    };
    let odd = [
        f32::NAN,
        -0.0,
        f32::from_bits(1), // the smallest subnormal
        f32::INFINITY,
        0.1 + 0.2,
    ];
    let mut pixels = Box::new([0u8; runtime::FRAME_BYTES]);
    for (i, p) in pixels.iter_mut().enumerate() {
        *p = (i * 7 + i / 192) as u8;
    }
    let mut w = LogWriter::create(&p, &meta, &policy).unwrap();
    let frame = Msg::Frame {
        episode: 0,
        index: 0,
        pixels: pixels.clone(),
    };
    w.write(5, &frame).unwrap();
    w.write(5, &Msg::Scalars(ScalarsMsg::new(0, 0, &odd)))
        .unwrap();
    let mut d = DecisionMsg {
        episode: 0,
        index: 0,
        action: 3,
        steer_tenths: -7,
        throttle_milli: 200,
        steer: -0.7,
        throttle: f32::NAN,
        steer_bits: (-0.7f32).to_bits(),
        throttle_bits: f32::NAN.to_bits() | 1,
        mask: (1 << 41) | 1,
        logits: vec![i32::MIN, -1, 0, i32::MAX],
        value: -12345,
        value_scale_bits: 0x3c23d70a,
        value_real: f32::NEG_INFINITY,
        compute_ns: u64::MAX,
    };
    w.write(5, &Msg::Decision(d.clone())).unwrap();
    w.finish(Default::default()).unwrap();

    let mut r = LogReader::open(&p).unwrap();
    let mut got = Vec::new();
    while let Some(ev) = r.next_event().unwrap() {
        got.push(ev);
    }
    assert_eq!(got[0], LogEvent::Run(meta));
    assert_eq!(got[1], LogEvent::Policy(policy));
    assert_eq!(
        got[2],
        LogEvent::Message {
            log_time: 5,
            msg: frame
        }
    );
    let LogEvent::Message {
        msg: Msg::Scalars(s),
        ..
    } = &got[3]
    else {
        panic!("{:?}", got[3]);
    };
    assert_eq!(s.values().map(f32::to_bits), odd.map(f32::to_bits));
    let LogEvent::Message {
        msg: Msg::Decision(back),
        ..
    } = &got[4]
    else {
        panic!("{:?}", got[4]);
    };
    assert_eq!(back.first_difference(&d), None);
    assert!(back.throttle.is_nan() && back.value_real.is_nan()); // JSON null reads as NaN
    assert_eq!(back.compute_ns, u64::MAX);
    // And the comparison does see a one-bit change.
    d.value_scale_bits ^= 1;
    assert_eq!(back.first_difference(&d).unwrap().0, "value_scale_bits");
    assert_eq!(got[5], LogEvent::Summary(Default::default()));
    assert_eq!(got.len(), 6);
}
