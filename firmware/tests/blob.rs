//! On-target: decoding the golden tiny blob from flash (zero-copy) and rejecting corrupted
//! copies in RAM with the right typed error.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use static_cell::ConstStaticCell;
use tfstl::encoder::MlpEncoder;
use tfstl::weights::{BlobError, Decoded, ShapeField, decode};
use tfstl_firmware::Aligned;
use tfstl_firmware::check::Suite;

const GOLDEN: &[u8] = include_bytes!("../../tests/golden/tiny.tfw");
const LEN: usize = GOLDEN.len();
static FLASH: &Aligned<[u8]> = &Aligned(*include_bytes!("../../tests/golden/tiny.tfw"));
static RAM: ConstStaticCell<Aligned<[u8; LEN + 16]>> = ConstStaticCell::new(Aligned([0; LEN + 16]));

type Tiny<'a> = Decoded<'a, MlpEncoder<'a, 1, 3>, 4, 3, 32, 4, 4>;

fn tiny(b: &[u8]) -> Result<Tiny<'_>, BlobError> {
    decode::<MlpEncoder<'_, 1, 3>, 4, 3, 32, 4, 4>(b)
}

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

/// Recomputes the body and header CRCs after an edit.
fn reseal(b: &mut [u8]) {
    let body = CRC.checksum(&b[48..]);
    b[36..40].copy_from_slice(&body.to_le_bytes());
    let head = CRC.checksum(&b[..40]);
    b[40..44].copy_from_slice(&head.to_le_bytes());
}

#[entry]
fn main() -> ! {
    let mut s = Suite::new("blob");
    match tiny(&FLASH.0) {
        Ok(d) => {
            s.check("decode_golden", true);
            s.check("shape_key", d.header.key.nh == 4 && d.header.key.code == 3);
            s.check(
                "provenance",
                d.provenance.seed == 7 && d.provenance.note == "golden",
            );
            s.check(
                "config",
                d.model.config.horizon == 55 && d.model.config.formula.len() == 15,
            );
            s.check(
                "zero_copy_from_flash",
                (d.model.policy.head.b.as_ptr() as usize) >= (FLASH.0.as_ptr() as usize)
                    && (d.model.policy.head.b.as_ptr() as usize) < FLASH.0.as_ptr() as usize + LEN,
            );
        }
        Err(_) => s.check("decode_golden", false),
    }
    s.check(
        "wrong_hidden_size",
        matches!(
            decode::<MlpEncoder<'_, 1, 3>, 8, 3, 32, 4, 4>(&FLASH.0),
            Err(BlobError::ShapeMismatch {
                field: ShapeField::Nh,
                expected: 8,
                found: 4
            })
        ),
    );
    s.check(
        "capacity_exceeded",
        matches!(
            decode::<MlpEncoder<'_, 1, 3>, 4, 3, 8, 4, 4>(&FLASH.0),
            Err(BlobError::CapacityExceeded {
                field: ShapeField::Nodes,
                ..
            })
        ),
    );
    s.check(
        "truncated",
        matches!(tiny(&FLASH.0[..LEN - 1]), Err(BlobError::Truncated { .. })),
    );
    s.check(
        "too_short_for_header",
        matches!(tiny(&FLASH.0[..20]), Err(BlobError::Truncated { .. })),
    );
    let buf = &mut RAM.take().0;
    let fresh = |buf: &mut [u8; LEN + 16]| {
        buf[..LEN].copy_from_slice(GOLDEN);
        buf[LEN..].fill(0);
    };
    fresh(buf);
    s.check("ram_copy_decodes", tiny(&buf[..LEN]).is_ok());
    s.check(
        "trailing_bytes",
        matches!(
            tiny(&buf[..LEN + 1]),
            Err(BlobError::TrailingBytes { extra: 1 })
        ),
    );
    buf[0] ^= 0x01;
    s.check(
        "bad_magic",
        matches!(tiny(&buf[..LEN]), Err(BlobError::BadMagic)),
    );
    fresh(buf);
    buf[4] = 2;
    s.check(
        "newer_version",
        matches!(
            tiny(&buf[..LEN]),
            Err(BlobError::UnsupportedVersion { found: 2 })
        ),
    );
    fresh(buf);
    buf[14] ^= 0x01;
    s.check(
        "header_checksum",
        matches!(tiny(&buf[..LEN]), Err(BlobError::HeaderChecksum)),
    );
    fresh(buf);
    buf[LEN - 9] ^= 0x40;
    s.check(
        "body_checksum",
        matches!(tiny(&buf[..LEN]), Err(BlobError::BodyChecksum { .. })),
    );
    fresh(buf);
    // The last tensor is `head.b`; its last value becomes NaN, checksums made valid again.
    buf[LEN - 4..LEN].copy_from_slice(&f32::NAN.to_le_bytes());
    reseal(&mut buf[..LEN]);
    s.check(
        "non_finite_weight",
        matches!(
            tiny(&buf[..LEN]),
            Err(BlobError::NonFinite { name: "head.b" })
        ),
    );
    // Shifted by 2 bytes: every check passes except the in-place view of the tensors.
    buf[2..2 + LEN].copy_from_slice(GOLDEN);
    s.check(
        "misaligned",
        matches!(tiny(&buf[2..2 + LEN]), Err(BlobError::Misaligned { .. })),
    );
    s.finish()
}
