//! Host side of the embedded check: runs a policy file over an input sequence and prints
//! one line per decision, in exactly the text the firmware prints over semihosting.
//!
//! `cargo run -p runtime --example embedded_host -- POLICY.rpol INPUTS.bin`
//!
//! With `--inputs OUT.bin N SEED` it writes an input sequence for the cost check: N seeded
//! random steps (noise frames, scalars anywhere in and beyond their ranges) followed by the
//! adversarial ones (all-0 and all-255 frames, NaN, ±inf and 1e30 scalars, the steering
//! state at both ends).
//!
//! With `--ops POLICY.rpol` it lists the file's ops instead, one line each: `op INDEX KIND
//! MACS` (the kinds of `model_format::op_name`, the stem being the one `Conv2d`), which the
//! embedded check joins with the firmware's instructions per op.
//!
//! INPUTS.bin is a sequence of records, one per step: a 64x64x3 u8 frame (12288 bytes),
//! then the five scalars as f32 little-endian (20 bytes). See fixtures/embedded/README.md.
use std::process::ExitCode;

use runtime::{Policy, FRAME_BYTES, SCALARS};

/// Bytes of one input record.
const RECORD: usize = FRAME_BYTES + 4 * SCALARS;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if let [_, flag, policy] = &args[..] {
        if flag == "--ops" {
            return list_ops(policy);
        }
    }
    if let [_, flag, out, n, seed] = &args[..] {
        if flag == "--inputs" {
            let (Ok(n), Ok(seed)) = (n.parse::<usize>(), seed.parse::<u64>()) else {
                eprintln!("--inputs OUT.bin N SEED: N and SEED are integers");
                return ExitCode::from(2);
            };
            return match std::fs::write(out, cost_inputs(n, seed)) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("{out}: {e}");
                    ExitCode::FAILURE
                }
            };
        }
    }
    let [_, policy, inputs] = &args[..] else {
        eprintln!("usage: embedded_host POLICY.rpol INPUTS.bin | embedded_host --ops POLICY.rpol");
        return ExitCode::from(2);
    };
    let read = |p: &str| std::fs::read(p).map_err(|e| format!("{p}: {e}"));
    let (file, inputs) = match (read(policy), read(inputs)) {
        (Ok(f), Ok(i)) => (f, i),
        (Err(e), _) | (_, Err(e)) => {
            eprintln!("{e}");
            return ExitCode::FAILURE;
        }
    };
    if inputs.len() % RECORD != 0 {
        eprintln!(
            "{}: {} bytes is not a whole number of {RECORD}-byte records",
            args[2],
            inputs.len()
        );
        return ExitCode::FAILURE;
    }
    let need = match Policy::arena_bytes(&file) {
        Ok(n) => n,
        Err(e) => {
            eprintln!("{policy}: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut arena = vec![0u8; need];
    let mut p = match Policy::new(&file, &mut arena) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{policy}: {e}");
            return ExitCode::FAILURE;
        }
    };
    for (i, rec) in inputs.chunks_exact(RECORD).enumerate() {
        let (frame, sc) = rec.split_at(FRAME_BYTES);
        let frame: &[u8; FRAME_BYTES] = frame.try_into().expect("record split");
        let mut scalars = [0f32; SCALARS];
        for (s, b) in scalars.iter_mut().zip(sc.chunks_exact(4)) {
            *s = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        println!("step {i} {}", p.step(frame, &scalars));
    }
    ExitCode::SUCCESS
}

/// Prints `op INDEX KIND MACS` for every op of the policy file.
fn list_ops(policy: &str) -> ExitCode {
    let bytes = match std::fs::read(policy) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("{policy}: {e}");
            return ExitCode::FAILURE;
        }
    };
    let file = match model_format::PolicyFile::parse(&bytes) {
        Ok(f) => f,
        Err(e) => {
            eprintln!("{policy}: {e}");
            return ExitCode::FAILURE;
        }
    };
    let tensors = file.tensors();
    for (i, op) in file.ops().enumerate() {
        let macs = model_format::check_op(i as u16, op, tensors).unwrap_or(0);
        let kind = match model_format::op_name(op) {
            "Conv2d" => "Stem",
            k => k,
        };
        println!("op {i} {kind} {macs}");
    }
    ExitCode::SUCCESS
}

/// `n` seeded random records, then the adversarial ones (see the module doc).
fn cost_inputs(n: usize, seed: u64) -> Vec<u8> {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    let mut out = Vec::with_capacity((n + 8) * RECORD);
    let mut push = |frame: &[u8], scalars: [f32; SCALARS]| {
        out.extend_from_slice(frame);
        for s in scalars {
            out.extend_from_slice(&s.to_le_bytes());
        }
    };
    for _ in 0..n {
        let frame: Vec<u8> = (0..FRAME_BYTES).map(|_| next() as u8).collect();
        let mut s = [0f32; SCALARS];
        for v in &mut s {
            // -1.5..1.5: in range and past both ends.
            *v = (next() % 3001) as f32 / 1000.0 - 1.5;
        }
        push(&frame, s);
    }
    let (zeros, full) = ([0u8; FRAME_BYTES], [255u8; FRAME_BYTES]);
    push(&zeros, [0.0; SCALARS]);
    push(&full, [1.0; SCALARS]);
    push(&zeros, [f32::NAN; SCALARS]);
    push(
        &full,
        [f32::INFINITY, f32::NEG_INFINITY, 1e30, -1e30, f32::NAN],
    );
    push(&zeros, [1.0, 1.0, 1.0, 1.0, 1.0]);
    push(&full, [0.0, 0.0, -1.0, -1.0, -1.0]);
    out
}
