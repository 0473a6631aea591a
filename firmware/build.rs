//! Build script: puts the board's `memory.x` (`boards/*/memory.x`, by the board feature) on
//! the linker path, copies the two blobs next to the build
//! outputs (so `include_bytes!` sees the one configured in `tfstl_episodes::fixed`, or the
//! `TFSTL_FW_BLOB_H32` / `TFSTL_FW_BLOB_H128` override), and runs the firmware's episodes on
//! the host with the same runtime code to write the expected hashes the firmware checks.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::{env, fs};
use tfstl::encoder::{MlpEncoder, MlpEncoderTape};
use tfstl::weights::{AlignedBlob, decode};
use tfstl_episodes::fixed::{self, CAP, FwState, NP, NS, NT};
use tfstl_episodes::{Episode, NoProbe, run_episode};

fn blob_path(root: &Path, default: &str, var: &str) -> PathBuf {
    println!("cargo:rerun-if-env-changed={var}");
    match env::var_os(var) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => root.join(default),
    }
}

/// Runs `episodes` on the host; returns the Rust source of the expected-results table.
fn expected<const NH: usize, const NE: usize>(
    name: &str,
    path: &Path,
    episodes: &[Episode],
    out: &Path,
) -> String {
    println!("cargo:rerun-if-changed={}", path.display());
    let bytes = fs::read(path)
        .unwrap_or_else(|e| panic!("firmware {name}: cannot read blob {}: {e}", path.display()));
    fs::write(out.join(format!("{name}.tfw")), &bytes).expect("write blob copy");
    let blob = AlignedBlob::new(&bytes);
    let decoded = decode::<MlpEncoder<'_, NP, NE>, NH, NE, CAP, NS, NT>(blob.bytes())
        .unwrap_or_else(|e| {
            panic!(
                "firmware {name} (NH {NH}, NE {NE}, MLP encoder over [x_cov]): blob {}: {e}",
                path.display()
            )
        });
    let model = decoded.model;
    // `w_hh` output-major (`tfstl::nn::RecurrentTranspose`), for the firmware's backward pass.
    let w_hh = model.policy.lstm.w_hh;
    let mut t = Vec::with_capacity(4 * NH * NH * 4);
    for gate in 0..4 {
        for j in 0..NH {
            for row in w_hh {
                t.extend_from_slice(&row[gate][j].to_ne_bytes());
            }
        }
    }
    fs::write(out.join(format!("{name}-whh-t.bin")), &t).expect("write transposed w_hh");
    let mut st = Box::new(FwState::<NH>::new());
    let mut scratch = MlpEncoderTape::<NE>::zeros();
    let mut src = format!("/// Host results for `{name}` ({}).\n", path.display());
    writeln!(
        src,
        "pub const {}: &[crate::Expected] = &[",
        name.to_uppercase()
    )
    .unwrap();
    for (i, ep) in episodes.iter().enumerate() {
        let r = run_episode(&model, ep, &[ep.x_cov], &mut scratch, &mut st, &mut NoProbe);
        match r {
            Ok(r) => writeln!(
                src,
                "    crate::Expected {{ hash: {:#018x}, rho_bits: {:#010x}, max_adapt: {} }},",
                r.hash,
                r.rho.to_bits(),
                r.max_adapt
            )
            .unwrap(),
            Err(e) => {
                println!("cargo:warning=firmware {name}: host episode {i} failed: {e}");
                writeln!(
                    src,
                    "    crate::Expected {{ hash: 0, rho_bits: u32::MAX, max_adapt: u8::MAX }},"
                )
                .unwrap();
            }
        }
    }
    src.push_str("];\n");
    src
}

fn main() {
    let out = PathBuf::from(env::var_os("OUT_DIR").expect("OUT_DIR"));
    let manifest = PathBuf::from(env::var_os("CARGO_MANIFEST_DIR").expect("manifest dir"));
    let root = manifest.parent().expect("repository root").to_path_buf();
    let board = if env::var_os("CARGO_FEATURE_NETDUINOPLUS2").is_some() {
        "netduinoplus2"
    } else if env::var_os("CARGO_FEATURE_STM32F4").is_some() {
        "stm32f4"
    } else {
        "mps2"
    };
    let memory = manifest.join("boards").join(board).join("memory.x");
    fs::copy(&memory, out.join("memory.x"))
        .unwrap_or_else(|e| panic!("copy {}: {e}", memory.display()));
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed={}", memory.display());
    println!("cargo:rerun-if-changed=build.rs");
    let h32 = blob_path(&root, fixed::h32::BLOB, "TFSTL_FW_BLOB_H32");
    let h128 = blob_path(&root, fixed::h128::BLOB, "TFSTL_FW_BLOB_H128");
    let mut src = String::new();
    src += &expected::<{ fixed::h32::NH }, { fixed::h32::NE }>(
        "h32",
        &h32,
        fixed::h32::EPISODES,
        &out,
    );
    src += &expected::<{ fixed::h128::NH }, { fixed::h128::NE }>(
        "h128",
        &h128,
        fixed::h128::EPISODES,
        &out,
    );
    fs::write(out.join("expected.rs"), src).expect("write expected.rs");
}
