use std::path::Path;
use trainer::mcap_log::read::Msg;
use trainer::mcap_log::{LogEvent, LogReader};
#[test]
fn scan() {
    let mut r = LogReader::open(Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../fixtures/logs/tiny-rel-0.5.mcap"))).unwrap();
    let mut steps = Vec::new();
    let mut policy = None;
    let mut frame = None;
    while let Some(ev) = r.next_event().unwrap() {
        match ev {
            LogEvent::Policy(p) => policy = Some(p),
            LogEvent::Message { msg: Msg::Frame { pixels, .. }, .. } => frame = Some(pixels),
            LogEvent::Message { msg: Msg::Scalars(s), .. } => steps.push((frame.take().unwrap(), s.values())),
            _ => {}
        }
    }
    let policy = policy.unwrap();
    let ep1 = &steps[40..];
    let mut arena = vec![0u8; runtime::Policy::arena_bytes(&policy).unwrap()];
    let mut p = runtime::Policy::new(&policy, &mut arena).unwrap();
    let run = |p: &mut runtime::Policy, k: usize, byte: Option<usize>| {
        p.reset();
        let mut last = None;
        for (i, (f, s)) in ep1[..=k].iter().enumerate() {
            let mut f = f.clone();
            if i == k { if let Some(b) = byte { f[b] ^= 0xff; } }
            last = Some(p.step(&f, s));
        }
        last.unwrap()
    };
    let base = run(&mut p, 12, None);
    let mut hits = 0;
    let mut first = Vec::new();
    for b in (0..12288).step_by(5) {
        let d = run(&mut p, 12, Some(b));
        if d != base { hits += 1; if first.len() < 20 { first.push(b); } }
    }
    eprintln!("hits {hits} of {} ; first {first:?}", 12288 / 5);
}
