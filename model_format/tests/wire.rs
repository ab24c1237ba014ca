//! The wire format, byte for byte (FORMAT.md). A failure here means the layout changed:
//! bump `FORMAT_VERSION` and regenerate the golden files.
use model_format::*;

#[test]
fn tensor_record_bytes() {
    let t = Tensor {
        shape: [4, 4, 80],
        rank: 3,
        dtype: DType::I8,
        scale: 0.5,
        zero_point: -128,
        offset: 300,
    };
    let b = postcard::to_allocvec(&t).unwrap();
    // shape u16 varints 4, 4, 80; rank 3; dtype variant 0; f32 0.5 LE; zig-zag(-128) = 255 -> ff 01; 300 -> ac 02.
    assert_eq!(
        b,
        [4, 4, 80, 3, 0, 0x00, 0x00, 0x00, 0x3f, 0xff, 0x01, 0xac, 0x02]
    );
}

#[test]
fn lut_op_record_bytes() {
    let table = [7u8; 3];
    let op = Op::Lut {
        input: 1,
        output: 2,
        table: &table,
    };
    assert_eq!(postcard::to_allocvec(&op).unwrap(), [7, 1, 2, 3, 7, 7, 7]);
}

#[test]
fn file_prefix_and_trailer() {
    let g = include_bytes!("../../fixtures/golden/tiny-rel-0.5.rpol");
    assert_eq!(&g[..6], b"RPOL\x03\x00");
    let n = g.len();
    assert_eq!(
        u32::from_le_bytes(g[n - 4..].try_into().unwrap()),
        crc32(&g[..n - 4])
    );
    // CRC-32/ISO-HDLC check value.
    assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
}
