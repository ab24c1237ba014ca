//! Fuzzes the policy file decoder past its CRC, and one runtime step of anything accepted.
//!
//! The input's length field and CRC are fixed up before parsing, so the fuzzer explores the
//! body's validation instead of being stopped by the checksum. Run from this folder:
//! `mkdir -p corpus/decode && cp ../fixtures/golden/*.rpol corpus/decode/`, then
//! `cargo +nightly fuzz run decode corpus/decode -- -max_total_time=300`.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = model_format::PolicyFile::parse(data);
    if data.len() < 14 {
        return;
    }
    let mut v = data.to_vec();
    let body = (v.len() - 14) as u32;
    v[6..10].copy_from_slice(&body.to_le_bytes());
    model_format::reseal(&mut v);
    if model_format::PolicyFile::parse(&v).is_ok() {
        let mut arena = vec![0u8; 1 << 20];
        if let Ok(mut p) = runtime::Policy::new(&v, &mut arena) {
            let d = p.step(&[128u8; 64 * 64 * 3], &[0.0, 0.5, f32::NAN, 1.0, 0.1]);
            assert!(d.mask.valid[d.action as usize]);
        }
    }
});
