//! Fuzzes `tfstl::weights::decode` at the golden blob's types (MLP, NH 4) and the paper's
//! (CNN 4×480×480, NH 128).
//!
//! The first input byte selects the mode: even — the rest is the blob as given (every change
//! must be rejected by a checksum or length check); odd — the body length and both CRCs are
//! repaired first, so mutations reach the postcard, configuration and tensor checks. A model
//! that decodes at the small types is also reset and stepped.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tfstl::controller::{ControllerState, Strategy};
use tfstl::encoder::{MlpEncoder, MlpEncoderTape, PaperCnn};
use tfstl::weights::{AlignedBlob, HEADER_LEN, decode};

const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC);

fn repair(b: &mut [u8]) {
    if b.len() < HEADER_LEN {
        return;
    }
    let body_len = (b.len() - HEADER_LEN) as u32;
    b[32..36].copy_from_slice(&body_len.to_le_bytes());
    let body_crc = CRC.checksum(&b[HEADER_LEN..]);
    b[36..40].copy_from_slice(&body_crc.to_le_bytes());
    let header_crc = CRC.checksum(&b[..40]);
    b[40..44].copy_from_slice(&header_crc.to_le_bytes());
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let mut bytes = rest.to_vec();
    if mode & 1 == 1 {
        repair(&mut bytes);
    }
    let a = AlignedBlob::new(&bytes);
    if let Ok(d) = decode::<MlpEncoder<1, 3>, 4, 3, 32, 4, 4>(a.bytes()) {
        let m = &d.model;
        let ctl = m.controller(Strategy::TfStar(1));
        let mut st = Box::new(ControllerState::<4, 2, 4, 55, 56, 4, 4, 32>::new());
        let env = vec![5.0; m.config.env_dim as usize];
        let x = [4.5, -3.0, 1.3, 0.8];
        let mut scratch = MlpEncoderTape::zeros();
        if m.reset(&ctl, &mut st, &env, &[0.5], &x, 1, &mut scratch)
            .is_ok()
        {
            let _ = ctl.step(&mut st, &x);
        }
    }
    let _ = decode::<PaperCnn, 128, 64, 32, 8, 8>(a.bytes());
});
