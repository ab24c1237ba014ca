//! int16 activations (format version 2): what validation accepts and what it refuses, each
//! refusal with its typed error. A minimal graph: frame -FC-> latent (int16); history
//! (int16) -FC-> hidden -Lut-> hidden2 -FC-> logits; scalars (int16) -FC-> value.

mod common;

use common::{header, t};
use model_format::*;

struct Blobs(Vec<[Vec<u8>; 4]>, Vec<u8>);

fn blobs() -> Blobs {
    let fc = |n: usize, c: usize| -> [Vec<u8>; 4] {
        let w = (0..n * c).map(|i| (i % 7) as u8).collect();
        let b = (0..c).flat_map(|i| (i as i32).to_le_bytes()).collect();
        let m = (0..c).flat_map(|_| (1i32 << 30).to_le_bytes()).collect();
        [w, b, m, vec![(-8i8) as u8; c]]
    };
    let table = (0..513i32)
        .flat_map(|k| ((k * 128 - 32768).max(0) as i16).to_le_bytes())
        .collect();
    Blobs(
        vec![fc(64 * 64 * 3, 4), fc(16, 6), fc(6, 10), fc(5, 1)],
        table,
    )
}

fn tensors() -> Vec<Tensor> {
    vec![
        t(&[64, 64, 3], DType::I8, -128, 1.0 / 255.0),
        t(&[4], DType::I16, 0, 0.001),
        t(&[4, 4], DType::I16, 0, 0.001),
        t(&[5], DType::I16, 0, 1e-4),
        t(&[10], DType::I32, 0, 0.01),
        t(&[1], DType::I32, 0, 0.01),
        t(&[6], DType::I16, 0, 0.002),
        t(&[6], DType::I16, 0, 0.002),
    ]
}

fn ops(b: &Blobs) -> Vec<Op<'_>> {
    let w = |k: usize| Weights {
        weights: &b.0[k][0],
        requant: Requant {
            bias: &b.0[k][1],
            multiplier: &b.0[k][2],
            shift: &b.0[k][3],
        },
    };
    vec![
        Op::FullyConnected {
            input: 0,
            output: 1,
            act: Clamp::NONE16,
            params: w(0),
        },
        Op::FullyConnected {
            input: 2,
            output: 6,
            act: Clamp { min: 0, max: 32767 },
            params: w(1),
        },
        Op::Lut {
            input: 6,
            output: 7,
            table: &b.1,
        },
        Op::FullyConnected {
            input: 7,
            output: 4,
            act: Clamp::NONE,
            params: w(2),
        },
        Op::FullyConnected {
            input: 3,
            output: 5,
            act: Clamp::NONE,
            params: w(3),
        },
    ]
}

/// Builds the graph after `edit` changes its tensors or ops.
fn build_with(
    edit: impl FnOnce(&mut Vec<Tensor>, &mut Vec<Op<'_>>),
) -> Result<Vec<u8>, FormatError> {
    let b = blobs();
    let (mut ts, mut os) = (tensors(), ops(&b));
    edit(&mut ts, &mut os);
    build(header(), &mut ts, &os)
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn an_int16_graph_validates_with_even_offsets_and_two_bytes_per_element() {
    let bytes = build_with(|_, _| {}).expect("the int16 graph builds");
    let f = PolicyFile::parse(&bytes).unwrap();
    for t in f.tensors() {
        if t.dtype == DType::I16 {
            assert_eq!(t.offset % 2, 0, "{t:?}");
            assert_eq!(t.bytes(), 2 * t.elements());
        }
    }
    assert_eq!(&bytes[4..6], &FORMAT_VERSION.to_le_bytes());
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn int16_tensor_with_a_zero_point_is_refused() {
    let e = build_with(|ts, _| ts[6].zero_point = 3).unwrap_err();
    assert!(
        matches!(e, FormatError::BadTensor { tensor: 6, reason } if reason.contains("zero point 0")),
        "{e:?}"
    );
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn int16_lookup_table_of_the_int8_length_is_refused() {
    static SHORT: [u8; 256] = [0; 256];
    let e = build_with(|_, os| {
        os[2] = Op::Lut {
            input: 6,
            output: 7,
            table: &SHORT,
        }
    })
    .unwrap_err();
    assert_eq!(
        e,
        FormatError::BlobLength {
            op: 2,
            blob: "table",
            expected: LUT16_BYTES as u64,
            found: 256
        }
    );
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn lut_between_int8_and_int16_is_refused() {
    let e = build_with(|ts, _| {
        ts[7].dtype = DType::I8;
        ts[7].zero_point = 0;
    })
    .unwrap_err();
    assert_eq!(
        e,
        FormatError::WrongDType {
            op: 2,
            tensor: 7,
            expected: "int16"
        }
    );
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn int8_clamp_bounds_beyond_int8_are_refused() {
    // Output 6 made int8: the int16 ReLU clamp [0, 32767] no longer fits it.
    let e = build_with(|ts, _| ts[6].dtype = DType::I8).unwrap_err();
    assert_eq!(
        e,
        FormatError::BadParam {
            op: 1,
            param: "clamp max",
            value: 32767
        }
    );
}

#[test]
#[cfg_attr(miri, ignore = "encodes a 64x64x3 graph: minutes under Miri")]
fn history_of_another_type_than_the_latent_is_refused() {
    let e = build_with(|ts, _| {
        ts[2].dtype = DType::I8;
    })
    .unwrap_err();
    assert!(matches!(e, FormatError::BadIo { .. }), "{e:?}");
}

#[test]
fn clamp_and_dtype_record_bytes() {
    // Clamp bounds are zig-zag varints of i16 (version 2); I16 is dtype variant 2.
    let c = Clamp {
        min: -128,
        max: 127,
    };
    assert_eq!(postcard::to_allocvec(&c).unwrap(), [0xff, 0x01, 0xfe, 0x01]);
    assert_eq!(postcard::to_allocvec(&DType::I16).unwrap(), [2]);
    assert_eq!(Clamp::none(DType::I16), Clamp::NONE16);
}
