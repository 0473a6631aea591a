//! The `.tfw` blob: round trip, the golden bytes that pin `docs/blob-format.md`, and one
//! rejection per check.

use tfstl::encoder::MlpEncoder;
use tfstl::model::ConfigError;
use tfstl::nn::ParamSet;
use tfstl::weights::{
    AlignedBlob, BlobError, ConfigWire, HEADER_LEN, Header, ShapeField, decode, encode,
    encoder_kind, write_blob,
};
use tfstl_tests::tiny::{self, CAP, NE, NH, NP, NS, NT};

type Enc<'a> = MlpEncoder<'a, NP, NE>;

fn blob() -> Vec<u8> {
    encode(&*tiny::params(), &tiny::config(), &tiny::provenance(), 0).unwrap()
}

fn dec(bytes: &[u8]) -> Result<(), BlobError> {
    let a = AlignedBlob::new(bytes);
    decode::<Enc, NH, NE, CAP, NS, NT>(a.bytes()).map(|_| ())
}

/// Rewrites the header (fixing its CRC) after `f` edits it.
fn with_header(bytes: &[u8], f: impl FnOnce(&mut Header)) -> Vec<u8> {
    let mut h = Header::parse(bytes).unwrap();
    f(&mut h);
    let mut out = bytes.to_vec();
    out[..HEADER_LEN].copy_from_slice(&h.to_bytes());
    out
}

/// Replaces the body (fixing length and CRC).
fn with_body(bytes: &[u8], body: &[u8]) -> Vec<u8> {
    let mut h = Header::parse(bytes).unwrap();
    h.body_len = body.len() as u32;
    h.body_crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(body);
    let mut out = h.to_bytes().to_vec();
    out.extend_from_slice(body);
    out
}

#[test]
fn round_trip_is_exact() {
    let bytes = blob();
    let a = AlignedBlob::new(&bytes);
    let d = decode::<Enc, NH, NE, CAP, NS, NT>(a.bytes()).unwrap();
    let p = tiny::params();
    assert_eq!(d.model.config, tiny::config());
    assert_eq!(d.provenance, tiny::provenance());
    assert_eq!(d.model.policy.lstm.w_ih, &p.lstm.w_ih);
    assert_eq!(d.model.policy.lstm.w_hh, &p.lstm.w_hh);
    assert_eq!(d.model.policy.head.w, &p.head.w);
    assert_eq!(d.model.encoder.l1.w, &p.encoder.l1.w);
    assert_eq!(d.model.init.c.l0.wb, &p.init.c.l0.wb);
    assert_eq!(d.header.key.nh, NH as u16);
    assert_eq!(d.header.key.encoder, encoder_kind::MLP);
    // The weights are viewed in place, not copied.
    let lo = a.bytes().as_ptr() as usize;
    let w = d.model.policy.lstm.w_ih.as_ptr() as usize;
    assert!(w > lo && w < lo + a.bytes().len());
    assert_eq!(w % 16, 0);
}

#[test]
fn golden_bytes() {
    let bytes = blob();
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/golden/tiny.tfw");
    if std::env::var_os("TFSTL_BLESS").is_some() {
        std::fs::write(path, &bytes).unwrap();
    }
    let golden = std::fs::read(path).expect("golden/tiny.tfw (TFSTL_BLESS=1 writes it)");
    assert_eq!(
        bytes, golden,
        "the blob layout changed: update docs/blob-format.md and bump the version, or re-bless"
    );
    // The header fields at the offsets docs/blob-format.md documents.
    assert_eq!(&bytes[0..4], b"\x89TFW");
    assert_eq!(u16::from_le_bytes([bytes[4], bytes[5]]), 1);
    assert_eq!(u16::from_le_bytes([bytes[6], bytes[7]]), 48);
    let le16 = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
    assert_eq!(
        [le16(8), le16(10), le16(12), le16(14)],
        [4, 2, NH as u16, 55]
    );
    assert_eq!(bytes[16], 1);
    assert_eq!([le16(18), le16(20), le16(22)], [NP as u16, 0, NE as u16]);
    assert_eq!([le16(24), le16(26), le16(28)], [15, 4, 2]);
    let le32 = |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    assert_eq!(le32(32) as usize, bytes.len() - 48);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);
    assert_eq!(le32(36), crc.checksum(&bytes[48..]));
    assert_eq!(le32(40), crc.checksum(&bytes[..40]));
}

#[test]
fn header_checks() {
    let b = blob();
    assert_eq!(
        dec(&b[..10]),
        Err(BlobError::Truncated {
            needed: 48,
            available: 10
        })
    );
    let mut m = b.clone();
    m[1] = b'X';
    assert_eq!(dec(&m), Err(BlobError::BadMagic));
    for v in [0u16, 2, 9] {
        let m = with_header(&b, |h| h.version = v);
        assert_eq!(dec(&m), Err(BlobError::UnsupportedVersion { found: v }));
    }
    let mut m = b.clone();
    m[13] ^= 0x40;
    assert_eq!(dec(&m), Err(BlobError::HeaderChecksum));
    let mut m = b.clone();
    m[6] = 40;
    assert_eq!(dec(&m), Err(BlobError::BadHeader));
}

#[test]
fn shape_key_against_the_build() {
    let b = blob();
    let a = AlignedBlob::new(&b);
    let e = decode::<Enc, 8, NE, CAP, NS, NT>(a.bytes()).unwrap_err();
    assert_eq!(
        e,
        BlobError::ShapeMismatch {
            field: ShapeField::Nh,
            expected: 8,
            found: NH as u32
        }
    );
    let e = decode::<MlpEncoder<2, NE>, NH, NE, CAP, NS, NT>(a.bytes()).unwrap_err();
    assert_eq!(
        e,
        BlobError::ShapeMismatch {
            field: ShapeField::EnvIn,
            expected: 2,
            found: 1
        }
    );
    let e = decode::<Enc, NH, NE, 8, NS, NT>(a.bytes()).unwrap_err();
    assert_eq!(
        e,
        BlobError::CapacityExceeded {
            field: ShapeField::Nodes,
            capacity: 8,
            found: 15
        }
    );
    let e = decode::<Enc, NH, NE, CAP, 3, NT>(a.bytes()).unwrap_err();
    assert_eq!(
        e,
        BlobError::CapacityExceeded {
            field: ShapeField::Signals,
            capacity: 3,
            found: 4
        }
    );
    let e = decode::<tfstl::encoder::PaperCnn, NH, 64, CAP, NS, NT>(a.bytes()).unwrap_err();
    assert!(matches!(
        e,
        BlobError::ShapeMismatch {
            field: ShapeField::Encoder,
            ..
        }
    ));
    let m = with_header(&b, |h| h.key.nodes = 14);
    assert_eq!(
        dec(&m),
        Err(BlobError::Inconsistent {
            field: ShapeField::Nodes
        })
    );
}

/// Every field of the shape key has its own check, each with its exact error: the key's
/// dimensions against the build (state, control, image, code, encoder kind), the capacities
/// (template terms), and the body-derived fields against the body (horizon, signals, terms).
#[test]
fn every_shape_key_field_is_checked() {
    let b = blob();
    let mismatch = |field, expected: usize, found: usize| {
        Err(BlobError::ShapeMismatch {
            field,
            expected: expected as u32,
            found: found as u32,
        })
    };
    let cases: [(fn(&mut Header), Result<(), BlobError>); 8] = [
        (|h| h.key.nx = 5, mismatch(ShapeField::Nx, 4, 5)),
        (|h| h.key.nu = 3, mismatch(ShapeField::Nu, 2, 3)),
        (|h| h.key.image = 64, mismatch(ShapeField::Image, 0, 64)),
        (
            |h| h.key.code = NE as u16 + 1,
            mismatch(ShapeField::Code, NE, NE + 1),
        ),
        (
            |h| h.key.horizon = 54,
            Err(BlobError::Inconsistent {
                field: ShapeField::Horizon,
            }),
        ),
        (
            |h| h.key.signals = 3,
            Err(BlobError::Inconsistent {
                field: ShapeField::Signals,
            }),
        ),
        (
            |h| h.key.terms = 1,
            Err(BlobError::Inconsistent {
                field: ShapeField::Terms,
            }),
        ),
        (
            |h| h.key.nodes = 14,
            Err(BlobError::Inconsistent {
                field: ShapeField::Nodes,
            }),
        ),
    ];
    for (edit, want) in cases {
        let m = with_header(&b, edit);
        assert_eq!(dec(&m), want, "{:?}", Header::parse(&m).unwrap().key);
    }
    // The blob itself, against builds with other encoders and capacities.
    let a = AlignedBlob::new(&b);
    let e = decode::<tfstl::encoder::PaperCnn, NH, 64, CAP, NS, NT>(a.bytes()).unwrap_err();
    assert_eq!(
        e,
        BlobError::ShapeMismatch {
            field: ShapeField::Encoder,
            expected: encoder_kind::CNN as u32,
            found: encoder_kind::MLP as u32,
        }
    );
    let e = decode::<Enc, NH, NE, CAP, NS, 1>(a.bytes()).unwrap_err();
    assert_eq!(
        e,
        BlobError::CapacityExceeded {
            field: ShapeField::Terms,
            capacity: 1,
            found: 2
        }
    );
}

#[test]
fn length_and_checksum() {
    let b = blob();
    let n = b.len() as u32;
    assert_eq!(
        dec(&b[..b.len() - 1]),
        Err(BlobError::Truncated {
            needed: n,
            available: n - 1
        })
    );
    let mut long = b.clone();
    long.extend_from_slice(&[0, 0, 0]);
    assert_eq!(dec(&long), Err(BlobError::TrailingBytes { extra: 3 }));
    let inflated = with_header(&b, |h| h.body_len += 100);
    assert!(matches!(dec(&inflated), Err(BlobError::Truncated { .. })));
    let mut flipped = b.clone();
    let last = flipped.len() - 5;
    flipped[last] ^= 1;
    assert!(matches!(dec(&flipped), Err(BlobError::BodyChecksum { .. })));
    assert_eq!(dec(&with_body(&b, &[0xff; 40])), Err(BlobError::Malformed));
}

#[test]
fn tensors_are_checked() {
    let p = tiny::params();
    let cfg = ConfigWire::from(&tiny::config());
    let prov = tiny::provenance();
    let good = blob();
    let key = Header::parse(&good).unwrap().key;
    let names: Vec<&str> = tfstl::weights::tensors::MLP_ENCODER
        .iter()
        .chain(&tfstl::weights::tensors::INIT)
        .chain(&tfstl::weights::tensors::LSTM)
        .chain(&tfstl::weights::tensors::HEAD)
        .copied()
        .collect();
    let shapes: Vec<Vec<u32>> = names.iter().map(|n| good_shape(&good, n)).collect();
    let tensors = |skip: Option<usize>, f: &dyn Fn(usize, &mut Vec<f32>, &mut Vec<u32>)| {
        let mut owned: Vec<(String, Vec<u32>, Vec<f32>)> = vec![];
        for i in 0..names.len() {
            if Some(i) == skip {
                continue;
            }
            let mut data = p.tensor(i).to_vec();
            let mut shape = shapes[i].clone();
            f(i, &mut data, &mut shape);
            owned.push((names[i].to_string(), shape, data));
        }
        owned
    };
    let build = |owned: &[(String, Vec<u32>, Vec<f32>)]| {
        let refs: Vec<(&str, &[u32], &[f32])> = owned
            .iter()
            .map(|(n, s, d)| (n.as_str(), &s[..], &d[..]))
            .collect();
        write_blob(&key, &cfg, &prov, &refs).unwrap()
    };
    // The same tensors rebuilt decode.
    assert_eq!(dec(&build(&tensors(None, &|_, _, _| {}))), Ok(()));
    assert_eq!(
        dec(&build(&tensors(Some(23), &|_, _, _| {}))),
        Err(BlobError::MissingTensor { name: "head.b" })
    );
    let nan = tensors(None, &|i, d, _| {
        if i == 18 {
            d[3] = f32::NAN
        }
    });
    assert_eq!(
        dec(&build(&nan)),
        Err(BlobError::NonFinite { name: "lstm.w_ih" })
    );
    let reshaped = tensors(None, &|i, _, s| {
        if i == 22 {
            s.swap(0, 1)
        }
    });
    assert_eq!(
        dec(&build(&reshaped)),
        Err(BlobError::TensorShape { name: "head.w" })
    );
    let mut dup = tensors(None, &|_, _, _| {});
    dup.push(dup[0].clone());
    assert_eq!(dec(&build(&dup)), Err(BlobError::DuplicateTensor));
    let mut extra = tensors(None, &|_, _, _| {});
    extra.push(("bonus".into(), vec![1], vec![0.5]));
    assert_eq!(dec(&build(&extra)), Err(BlobError::UnexpectedTensor));
    // Misaligned: the blob one byte off a 16-byte boundary.
    let a = AlignedBlob::new(&[&[0u8][..], &good[..]].concat());
    assert!(matches!(
        decode::<Enc, NH, NE, CAP, NS, NT>(&a.bytes()[1..]),
        Err(BlobError::Misaligned { .. })
    ));
}

fn good_shape(blob: &[u8], name: &str) -> Vec<u32> {
    let body: tfstl::weights::Body<CAP, NS, NT> =
        postcard::from_bytes(&blob[HEADER_LEN..]).unwrap();
    body.tensors
        .iter()
        .find(|t| t.name == name)
        .unwrap()
        .shape
        .to_vec()
}

#[test]
fn configuration_is_checked() {
    let mut cfg = tiny::config();
    cfg.input.std[2] = 0.0;
    assert_eq!(
        encode(&*tiny::params(), &cfg, &tiny::provenance(), 0).map(|_| ()),
        Err(BlobError::Config(ConfigError::OutOfRange {
            field: "input.std"
        }))
    );
    // A blob whose body carries the bad config (written around the encoder's check).
    let good = blob();
    let key = Header::parse(&good).unwrap().key;
    let body: tfstl::weights::Body<CAP, NS, NT> =
        postcard::from_bytes(&good[HEADER_LEN..]).unwrap();
    let mut wire = body.config.clone();
    wire.dynamics.dt = -1.0;
    let refs: Vec<(&str, &[u32], Vec<f32>)> = body
        .tensors
        .iter()
        .map(|t| {
            let d: Vec<f32> = t
                .data
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
                .collect();
            (t.name, &t.shape[..], d)
        })
        .collect();
    let refs2: Vec<(&str, &[u32], &[f32])> =
        refs.iter().map(|(n, s, d)| (*n, *s, &d[..])).collect();
    let bad = write_blob(&key, &wire, &body.provenance, &refs2).unwrap();
    assert!(matches!(
        dec(&bad),
        Err(BlobError::Config(ConfigError::Dynamics(_)))
    ));
}
