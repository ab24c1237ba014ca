//! Every malformed policy file is refused with the right typed error, and nothing panics.
//!
//! Uses the golden file (`fixtures/golden/tiny-rel-0.5.rpol`, regenerate with
//! `REINS_REGENERATE=1 cargo test -p trainer --test golden`) and a minimal hand-built graph.
//!
//! Under Miri (`cargo +nightly miri test -p model_format`, in CI) the decoder's tests run:
//! the golden file's cuts and flips that parse it a few times, and random bytes. Those that
//! encode the hand-built graph (a 49 KB weight blob, 25-60 s each there) or sweep every
//! prefix and bit of the golden file are left to the normal run.

mod common;

use common::{header, t};
use model_format::*;

const GOLDEN: &[u8] = include_bytes!("../../fixtures/golden/tiny-rel-0.5.rpol");

/// A minimal valid graph: frame -FC-> latent; history -FC-> logits; scalars -FC-> value.
struct Mini {
    blobs: Vec<Vec<u8>>,
    tensors: Vec<Tensor>,
}

impl Mini {
    fn new() -> Mini {
        let tensors = vec![
            t(&[64, 64, 3], DType::I8, -128, 1.0 / 255.0),
            t(&[4], DType::I8, -128, 0.1),
            t(&[4, 4], DType::I8, -128, 0.1),
            t(&[5], DType::I8, 0, 1.0 / 127.0),
            t(&[10], DType::I32, 0, 0.01),
            t(&[1], DType::I32, 0, 0.01),
        ];
        let fc = |n: usize, c: usize| -> [Vec<u8>; 4] {
            let w = (0..n * c).map(|i| (i % 7) as u8).collect();
            let b = (0..c).flat_map(|i| (i as i32).to_le_bytes()).collect();
            let m = (0..c).flat_map(|_| (1i32 << 30).to_le_bytes()).collect();
            let s = vec![(-8i8) as u8; c];
            [w, b, m, s]
        };
        let mut blobs = Vec::new();
        blobs.extend(fc(64 * 64 * 3, 4));
        blobs.extend(fc(16, 10));
        blobs.extend(fc(5, 1));
        Mini { blobs, tensors }
    }
    fn ops(&self) -> Vec<Op<'_>> {
        let w = |k: usize| Weights {
            weights: &self.blobs[4 * k],
            requant: Requant {
                bias: &self.blobs[4 * k + 1],
                multiplier: &self.blobs[4 * k + 2],
                shift: &self.blobs[4 * k + 3],
            },
        };
        vec![
            Op::FullyConnected {
                input: 0,
                output: 1,
                act: Clamp::NONE,
                params: w(0),
            },
            Op::FullyConnected {
                input: 2,
                output: 4,
                act: Clamp::NONE,
                params: w(1),
            },
            Op::FullyConnected {
                input: 3,
                output: 5,
                act: Clamp::NONE,
                params: w(2),
            },
        ]
    }
}

fn mini_file() -> (Vec<u8>, Header<'static>, Vec<Tensor>) {
    let m = Mini::new();
    let ops = m.ops();
    let mut tensors = m.tensors.clone();
    let bytes = build(header(), &mut tensors, &ops).expect("mini graph builds");
    let h = PolicyFile::parse(&bytes).unwrap().header;
    let h = Header {
        provenance: header().provenance,
        ..h
    };
    (bytes, h, tensors)
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn mini_graph_round_trips_with_planned_arena_and_macs() {
    let (bytes, h, _) = mini_file();
    let f = PolicyFile::parse(&bytes).unwrap();
    assert_eq!(f.header.macs_per_step, 12288 * 4 + 16 * 10 + 5);
    assert_eq!(f.header, h);
    assert_eq!(f.ops().count(), 3);
    assert!(f.header.arena_bytes >= 12288 + 16);
}

#[test]
#[cfg_attr(
    miri,
    ignore = "tens of thousands of whole-file parses: hours under Miri"
)]
fn every_truncation_of_the_golden_file_is_refused() {
    for n in 0..GOLDEN.len() {
        let e = PolicyFile::parse(&GOLDEN[..n]).unwrap_err();
        // Before the length field: wrong magic for nothing at all is still "truncated".
        assert!(
            matches!(e, FormatError::Truncated { .. }),
            "prefix {n}: {e:?}"
        );
    }
    assert!(PolicyFile::parse(GOLDEN).is_ok());
}

#[test]
fn a_golden_file_cut_in_half_reports_truncation_with_the_numbers() {
    let half = &GOLDEN[..GOLDEN.len() / 2];
    assert_eq!(
        PolicyFile::parse(half).unwrap_err(),
        FormatError::Truncated {
            needed: GOLDEN.len() as u64,
            available: half.len() as u64
        }
    );
    assert_eq!(
        PolicyFile::parse(&GOLDEN[..5]).unwrap_err(),
        FormatError::Truncated {
            needed: 14,
            available: 5
        }
    );
    let mut long = GOLDEN.to_vec();
    long.push(0);
    assert_eq!(
        PolicyFile::parse(&long).unwrap_err(),
        FormatError::TrailingBytes { count: 1 }
    );
}

#[test]
#[cfg_attr(
    miri,
    ignore = "tens of thousands of whole-file parses: hours under Miri"
)]
fn every_single_bit_flip_of_the_golden_file_is_refused() {
    let mut b = GOLDEN.to_vec();
    for i in 0..b.len() {
        for bit in 0..8 {
            b[i] ^= 1 << bit;
            assert!(
                PolicyFile::parse(&b).is_err(),
                "flip byte {i} bit {bit} accepted"
            );
            b[i] ^= 1 << bit;
        }
    }
}

#[test]
fn wrong_magic_is_named() {
    let mut b = GOLDEN.to_vec();
    b[..4].copy_from_slice(b"PK\x03\x04");
    assert_eq!(
        PolicyFile::parse(&b).unwrap_err(),
        FormatError::BadMagic {
            expected: *b"RPOL",
            found: *b"PK\x03\x04"
        }
    );
}

#[test]
fn future_version_is_refused_before_the_crc() {
    let mut b = GOLDEN.to_vec();
    b[4..6].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    assert_eq!(
        PolicyFile::parse(&b).unwrap_err(),
        FormatError::UnsupportedVersion {
            found: FORMAT_VERSION + 1,
            supported: FORMAT_VERSION
        }
    );
}

/// A version-1 file (before int16 activations) is refused by version, with what to do.
#[test]
fn version_1_file_is_refused_with_a_re_export_hint() {
    let mut b = GOLDEN.to_vec();
    b[4..6].copy_from_slice(&1u16.to_le_bytes());
    let e = PolicyFile::parse(&b).unwrap_err();
    assert_eq!(
        e,
        FormatError::UnsupportedVersion {
            found: 1,
            supported: FORMAT_VERSION
        }
    );
    assert!(e.to_string().contains("re-export"), "{e}");
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn blob_length_pointing_past_the_end_is_malformed() {
    // The last op's last blob is the value head's shift (1 byte): its varint length byte sits
    // just before it. Claim 100 bytes instead and reseal the CRC.
    let (mut b, _, _) = mini_file();
    let len_at = b.len() - 4 - 1 - 1;
    assert_eq!(b[len_at], 1);
    b[len_at] = 100;
    reseal(&mut b);
    assert!(matches!(
        PolicyFile::parse(&b).unwrap_err(),
        FormatError::Malformed {
            record: Record::Op(2),
            ..
        }
    ));
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn shape_inconsistent_with_blob_is_refused() {
    let m = Mini::new();
    let mut ops = m.ops();
    let short = [0u8; 15];
    if let Op::FullyConnected { params, .. } = &mut ops[1] {
        params.weights = &short[..];
    }
    let (_, h, tensors) = mini_file();
    let b = encode_unchecked(&h, &tensors, &ops).unwrap();
    assert_eq!(
        PolicyFile::parse(&b).unwrap_err(),
        FormatError::BlobLength {
            op: 1,
            blob: "weights",
            expected: 160,
            found: 15
        }
    );
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn arena_smaller_than_the_plan_is_refused() {
    let (_, h, tensors) = mini_file();
    let m = Mini::new();
    let h = Header {
        arena_bytes: h.arena_bytes - 1,
        ..h
    };
    let b = encode_unchecked(&h, &tensors, &m.ops()).unwrap();
    assert!(matches!(
        PolicyFile::parse(&b).unwrap_err(),
        FormatError::ArenaOverflow { .. }
    ));
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn overlapping_live_tensors_are_refused() {
    let (_, h, mut tensors) = mini_file();
    // Put the latent on top of the frame: both live during op 0.
    tensors[1].offset = tensors[0].offset;
    let m = Mini::new();
    let b = encode_unchecked(&h, &tensors, &m.ops()).unwrap();
    assert!(matches!(
        PolicyFile::parse(&b).unwrap_err(),
        FormatError::ArenaOverlap { .. }
    ));
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn wrong_mac_count_is_refused() {
    let (_, h, tensors) = mini_file();
    let m = Mini::new();
    let h = Header {
        macs_per_step: h.macs_per_step + 1,
        ..h
    };
    let b = encode_unchecked(&h, &tensors, &m.ops()).unwrap();
    assert!(matches!(
        PolicyFile::parse(&b).unwrap_err(),
        FormatError::MacMismatch { .. }
    ));
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn observation_feature_bits_this_version_does_not_define_are_refused() {
    let (_, h, tensors) = mini_file();
    let m = Mini::new();
    assert_eq!(h.observation.features, obs_features::OBSERVATION);
    let with_features = |features: u8| {
        let observation = ObservationSpec {
            features,
            ..h.observation
        };
        encode_unchecked(&Header { observation, ..h }, &tensors, &m.ops()).unwrap()
    };
    assert!(matches!(
        PolicyFile::parse(&with_features(obs_features::ALL | 0x80)).unwrap_err(),
        FormatError::BadObservation { .. }
    ));
    // The paper's own observation (no feature bit) is a valid file.
    let paper = with_features(0);
    assert_eq!(
        PolicyFile::parse(&paper)
            .unwrap()
            .header
            .observation
            .features,
        0
    );
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn encoder_reading_scalars_is_refused() {
    let (_, h, tensors) = mini_file();
    let m = Mini::new();
    let mut ops = m.ops();
    ops.swap(0, 2); // the value FC (reads scalars) now runs in the encoder stage
    let b = encode_unchecked(&h, &tensors, &ops).unwrap();
    assert!(PolicyFile::parse(&b).is_err());
}

#[test]
fn random_bytes_never_panic() {
    use proptest::prelude::*;
    let cases = if cfg!(miri) { 8 } else { 256 };
    proptest!(ProptestConfig::with_cases(cases), |(data in proptest::collection::vec(any::<u8>(), 0..512))| {
        let _ = PolicyFile::parse(&data);
        let mut v = b"RPOL\x01\x00".to_vec();
        v.extend_from_slice(&(data.len() as u32).to_le_bytes());
        v.extend_from_slice(&data);
        v.extend_from_slice(&[0; 4]);
        reseal(&mut v);
        let _ = PolicyFile::parse(&v);
    });
}
