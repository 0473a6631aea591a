//! The paper's `STLCNNPolicy` state_dict (PyTorch names, `[out, in]` weights) ↔ our tensors.
//!
//! | PyTorch key | shape | ours |
//! |---|---|---|
//! | `cnn.0.weight`, `cnn.0.bias` | `[C1, C, K, K]`, `[C1]` | `cnn.conv1.w`, `.b` (same layout) |
//! | `cnn.1.{weight,bias,running_mean,running_var}` | `[C1]` | `cnn.bn.{weight,bias,mean,var}` |
//! | `cnn.4.weight`, `cnn.4.bias` | `[1, C1, K, K]`, `[1]` | `cnn.conv2.w` `[C1, K, K]`, `.b` |
//! | `env_mlp.0.weight`, `.bias` | `[NE, NP]`, `[NE]` | `enc.l0.w` (transposed), `.b` |
//! | `env_mlp.2.weight`, `.bias` | `[NE, NE]`, `[NE]` | `enc.l1.w` (transposed), `.b` |
//! | `lstm.weight_ih_l0`, `lstm.weight_hh_l0` | `[4NH, 4]`, `[4NH, NH]` | `lstm.w_ih` `[4][gate][NH]`, `lstm.w_hh` `[NH][gate][NH]` |
//! | `lstm.bias_ih_l0`, `lstm.bias_hh_l0` | `[4NH]` | `lstm.b_ih`, `lstm.b_hh` `[gate][NH]` |
//! | `proj.0.weight`, `.bias` | `[2, NH]`, `[2]` | `head.w` `[NH, 2]`, `head.b` |
//! | `initialize_rnn_{h,c}.0.weight`, `.bias` | `[NH, NE + 4]`, `[NH]` | `init.{h,c}.l0.wa` `[NE, NH]` + `.wb` `[4, NH]`, `.b` |
//! | `initialize_rnn_{h,c}.{2,4}.weight`, `.bias` | `[NH, NH]`, `[NH]` | `init.{h,c}.l{1,2}.w` (transposed), `.b` |
//! | `stats.mean`, `stats.std` | `[6]` | standardisation of `[x, y, ψ, V]` and `[a, δ]` |
//!
//! `env_mlp.*` (an `nn.Sequential(Linear(NP, NE), Tanh(), Linear(NE, NE), Tanh())` named
//! `env_mlp`) is our naming for an MLP-encoder model in PyTorch form; a model has either it or
//! `cnn.*`. `cnn.1.num_batches_tracked` is ignored.

use super::tensors::TensorFile;
use crate::tfw::shape::{cnn_sides, shape_text};
use crate::tfw::{EncoderShape, ModelShape, Tensor};
use tfstl::model::{NU, NX};

/// Keys that are read but carry nothing the runtime needs.
pub fn ignored(name: &str) -> bool {
    name.ends_with("num_batches_tracked")
}

/// Whether a tensor file uses the paper's PyTorch names.
pub fn is_pytorch(f: &TensorFile) -> bool {
    f.tensors
        .iter()
        .any(|t| t.name.starts_with("lstm.weight_") || t.name.starts_with("initialize_rnn_"))
}

/// `[rows][cols]` → `[cols][rows]`.
pub fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut out = vec![0.0; w.len()];
    for r in 0..rows {
        for c in 0..cols {
            out[c * rows + r] = w[r * cols + c];
        }
    }
    out
}

/// Collects shape problems while reading a state_dict, so all are reported at once.
struct Reader<'a> {
    file: &'a TensorFile,
    used: Vec<&'a str>,
    issues: Vec<String>,
}

impl<'a> Reader<'a> {
    fn get(&mut self, key: &str, shape: &[usize], why: &str) -> Option<&'a [f32]> {
        let Some(t) = self.file.get(key) else {
            self.issues.push(format!(
                "{key} is missing (expected shape {})",
                shape_text(shape)
            ));
            return None;
        };
        self.used.push(&t.name);
        if t.shape != shape {
            self.issues.push(format!(
                "{key} has shape {}, expected {}{why}",
                shape_text(&t.shape),
                shape_text(shape)
            ));
            return None;
        }
        if t.data.iter().any(|v| !v.is_finite()) {
            self.issues.push(format!("{key} holds NaN or infinity"));
            return None;
        }
        Some(&t.data)
    }

    fn shape_of(&self, key: &str) -> Option<&'a [usize]> {
        self.file.get(key).map(|t| &t.shape[..])
    }
}

fn push(out: &mut Vec<Tensor>, name: &str, shape: &[usize], data: Vec<f32>) {
    out.push(Tensor {
        name: name.into(),
        shape: shape.to_vec(),
        data,
    });
}

/// The hidden size and where it was read.
fn infer_nh(r: &Reader<'_>) -> Result<(usize, &'static str), String> {
    if let Some(&[rows, cols]) = r.shape_of("lstm.weight_ih_l0") {
        if rows % 4 == 0 && rows > 0 && cols == NX {
            return Ok((rows / 4, "lstm.weight_ih_l0"));
        }
        return Err(format!(
            "lstm.weight_ih_l0 has shape {}, expected [4·NH, {NX}]",
            shape_text(&[rows, cols])
        ));
    }
    match r.shape_of("lstm.weight_hh_l0") {
        Some(&[rows, nh]) if rows == 4 * nh && nh > 0 => Ok((nh, "lstm.weight_hh_l0")),
        _ => Err("cannot infer NH: lstm.weight_ih_l0 is missing".into()),
    }
}

/// Reads a paper-layout state_dict: our tensors in blob order, the model's shape, and the
/// standardisation `stats.{mean,std}` if present. `image_side` is the CNN's image side.
pub fn from_pytorch(
    file: &TensorFile,
    image_side: usize,
) -> Result<(Vec<Tensor>, ModelShape, Option<([f32; 6], [f32; 6])>), String> {
    let mut r = Reader {
        file,
        used: Vec::new(),
        issues: Vec::new(),
    };
    let (nh, nh_from) = infer_nh(&r)?;
    let why_nh = format!(" (NH = {nh} from {nh_from})");
    let mut out = Vec::new();
    let (encoder, ne_from) = if let Some(s) = r.shape_of("cnn.0.weight") {
        let &[c1, c, k, k2] = s else {
            return Err(format!(
                "cnn.0.weight has shape {}, expected [C1, C, K, K]",
                shape_text(s)
            ));
        };
        if k != k2 || k == 0 || c1 == 0 || c == 0 {
            return Err(format!(
                "cnn.0.weight has shape {}, expected a square kernel [C1, C, K, K]",
                shape_text(s)
            ));
        }
        let (_, _, s2) = cnn_sides(image_side, k).ok_or_else(|| {
            format!("a {image_side}-pixel image is too small for kernel {k} (see --image-side)")
        })?;
        let why = format!(" (C1 = {c1}, C = {c}, K = {k} from cnn.0.weight)");
        let enc = EncoderShape::Cnn {
            channels: c,
            c1,
            k,
            side: image_side,
            ne: s2 * s2,
        };
        if let Some(w) = r.get("cnn.0.weight", &[c1, c, k, k], "") {
            push(&mut out, "cnn.conv1.w", &[c1, c, k, k], w.to_vec());
        }
        let pairs = [
            ("cnn.0.bias", "cnn.conv1.b"),
            ("cnn.1.weight", "cnn.bn.weight"),
            ("cnn.1.bias", "cnn.bn.bias"),
            ("cnn.1.running_mean", "cnn.bn.mean"),
            ("cnn.1.running_var", "cnn.bn.var"),
        ];
        for (key, ours) in pairs {
            if let Some(v) = r.get(key, &[c1], &why) {
                push(&mut out, ours, &[c1], v.to_vec());
            }
        }
        if let Some(v) = r.get("cnn.4.weight", &[1, c1, k, k], &why) {
            push(&mut out, "cnn.conv2.w", &[c1, k, k], v.to_vec());
        }
        if let Some(v) = r.get("cnn.4.bias", &[1], "") {
            push(&mut out, "cnn.conv2.b", &[1], v.to_vec());
        }
        let from = format!("the CNN on {image_side}-pixel images");
        (enc, from)
    } else if let Some(s) = r.shape_of("env_mlp.0.weight") {
        let &[ne, np] = s else {
            return Err(format!(
                "env_mlp.0.weight has shape {}, expected [NE, NP]",
                shape_text(s)
            ));
        };
        let why = format!(" (NE = {ne} from env_mlp.0.weight)");
        if let Some(w) = r.get("env_mlp.0.weight", &[ne, np], "") {
            push(&mut out, "enc.l0.w", &[np, ne], transpose(w, ne, np));
        }
        if let Some(b) = r.get("env_mlp.0.bias", &[ne], &why) {
            push(&mut out, "enc.l0.b", &[ne], b.to_vec());
        }
        if let Some(w) = r.get("env_mlp.2.weight", &[ne, ne], &why) {
            push(&mut out, "enc.l1.w", &[ne, ne], transpose(w, ne, ne));
        }
        if let Some(b) = r.get("env_mlp.2.bias", &[ne], &why) {
            push(&mut out, "enc.l1.b", &[ne], b.to_vec());
        }
        (EncoderShape::Mlp { np, ne }, "env_mlp.0.weight".to_string())
    } else {
        return Err("no encoder: expected cnn.0.weight (the paper's CNN) or env_mlp.0.weight (an MLP encoder)".into());
    };
    let ne = encoder.ne();
    let why_init = format!(" (NH = {nh} from {nh_from}, NE = {ne} from {ne_from})");
    for (net, ours) in [
        ("initialize_rnn_h", "init.h"),
        ("initialize_rnn_c", "init.c"),
    ] {
        if let Some(w) = r.get(&format!("{net}.0.weight"), &[nh, ne + NX], &why_init) {
            let t = transpose(w, nh, ne + NX); // [NE + 4][NH]
            push(
                &mut out,
                &format!("{ours}.l0.wa"),
                &[ne, nh],
                t[..ne * nh].to_vec(),
            );
            push(
                &mut out,
                &format!("{ours}.l0.wb"),
                &[NX, nh],
                t[ne * nh..].to_vec(),
            );
        }
        if let Some(b) = r.get(&format!("{net}.0.bias"), &[nh], &why_nh) {
            push(&mut out, &format!("{ours}.l0.b"), &[nh], b.to_vec());
        }
        for (idx, layer) in [(2, "l1"), (4, "l2")] {
            if let Some(w) = r.get(&format!("{net}.{idx}.weight"), &[nh, nh], &why_nh) {
                push(
                    &mut out,
                    &format!("{ours}.{layer}.w"),
                    &[nh, nh],
                    transpose(w, nh, nh),
                );
            }
            if let Some(b) = r.get(&format!("{net}.{idx}.bias"), &[nh], &why_nh) {
                push(&mut out, &format!("{ours}.{layer}.b"), &[nh], b.to_vec());
            }
        }
    }
    if let Some(w) = r.get("lstm.weight_ih_l0", &[4 * nh, NX], &why_nh) {
        push(
            &mut out,
            "lstm.w_ih",
            &[NX, 4, nh],
            transpose(w, 4 * nh, NX),
        );
    }
    if let Some(w) = r.get("lstm.weight_hh_l0", &[4 * nh, nh], &why_nh) {
        push(
            &mut out,
            "lstm.w_hh",
            &[nh, 4, nh],
            transpose(w, 4 * nh, nh),
        );
    }
    for (key, ours) in [
        ("lstm.bias_ih_l0", "lstm.b_ih"),
        ("lstm.bias_hh_l0", "lstm.b_hh"),
    ] {
        if let Some(b) = r.get(key, &[4 * nh], &why_nh) {
            push(&mut out, ours, &[4, nh], b.to_vec());
        }
    }
    if let Some(w) = r.get("proj.0.weight", &[NU, nh], &why_nh) {
        push(&mut out, "head.w", &[nh, NU], transpose(w, NU, nh));
    }
    if let Some(b) = r.get("proj.0.bias", &[NU], "") {
        push(&mut out, "head.b", &[NU], b.to_vec());
    }
    let stats = match (file.get("stats.mean"), file.get("stats.std")) {
        (None, None) => None,
        _ => {
            let m = r.get("stats.mean", &[NX + NU], " ([x, y, psi, V, a, delta])");
            let s = r.get("stats.std", &[NX + NU], " ([x, y, psi, V, a, delta])");
            match (m, s) {
                (Some(m), Some(s)) => Some((
                    m.try_into().unwrap_or([0.0; 6]),
                    s.try_into().unwrap_or([0.0; 6]),
                )),
                _ => None,
            }
        }
    };
    for t in &file.tensors {
        if !r.used.contains(&t.name.as_str()) {
            r.issues.push(format!("unexpected tensor {}", t.name));
        }
    }
    if !r.issues.is_empty() {
        return Err(r.issues.join("; "));
    }
    Ok((out, ModelShape { nh, encoder }, stats))
}

/// Our tensors (blob order) in the paper's layout, plus `stats.{mean,std}`.
pub fn to_pytorch(
    tensors: &[Tensor],
    shape: &ModelShape,
    mean: [f32; 6],
    std: [f32; 6],
) -> Vec<Tensor> {
    let nh = shape.nh;
    let ne = shape.encoder.ne();
    let get = |n: &str| -> &[f32] {
        tensors
            .iter()
            .find(|t| t.name == n)
            .map_or(&[][..], |t| &t.data[..])
    };
    let mut out = Vec::new();
    match shape.encoder {
        EncoderShape::Cnn {
            channels, c1, k, ..
        } => {
            push(
                &mut out,
                "cnn.0.weight",
                &[c1, channels, k, k],
                get("cnn.conv1.w").to_vec(),
            );
            let pairs = [
                ("cnn.0.bias", "cnn.conv1.b"),
                ("cnn.1.weight", "cnn.bn.weight"),
                ("cnn.1.bias", "cnn.bn.bias"),
                ("cnn.1.running_mean", "cnn.bn.mean"),
                ("cnn.1.running_var", "cnn.bn.var"),
            ];
            for (key, ours) in pairs {
                push(&mut out, key, &[c1], get(ours).to_vec());
            }
            push(
                &mut out,
                "cnn.4.weight",
                &[1, c1, k, k],
                get("cnn.conv2.w").to_vec(),
            );
            push(&mut out, "cnn.4.bias", &[1], get("cnn.conv2.b").to_vec());
        }
        EncoderShape::Mlp { np, ne } => {
            push(
                &mut out,
                "env_mlp.0.weight",
                &[ne, np],
                transpose(get("enc.l0.w"), np, ne),
            );
            push(&mut out, "env_mlp.0.bias", &[ne], get("enc.l0.b").to_vec());
            push(
                &mut out,
                "env_mlp.2.weight",
                &[ne, ne],
                transpose(get("enc.l1.w"), ne, ne),
            );
            push(&mut out, "env_mlp.2.bias", &[ne], get("enc.l1.b").to_vec());
        }
    }
    for (net, ours) in [
        ("initialize_rnn_h", "init.h"),
        ("initialize_rnn_c", "init.c"),
    ] {
        let mut w0 = get(&format!("{ours}.l0.wa")).to_vec();
        w0.extend_from_slice(get(&format!("{ours}.l0.wb")));
        push(
            &mut out,
            &format!("{net}.0.weight"),
            &[nh, ne + NX],
            transpose(&w0, ne + NX, nh),
        );
        push(
            &mut out,
            &format!("{net}.0.bias"),
            &[nh],
            get(&format!("{ours}.l0.b")).to_vec(),
        );
        for (idx, layer) in [(2, "l1"), (4, "l2")] {
            let w = transpose(get(&format!("{ours}.{layer}.w")), nh, nh);
            push(&mut out, &format!("{net}.{idx}.weight"), &[nh, nh], w);
            let b = get(&format!("{ours}.{layer}.b")).to_vec();
            push(&mut out, &format!("{net}.{idx}.bias"), &[nh], b);
        }
    }
    push(
        &mut out,
        "lstm.weight_ih_l0",
        &[4 * nh, NX],
        transpose(get("lstm.w_ih"), NX, 4 * nh),
    );
    push(
        &mut out,
        "lstm.weight_hh_l0",
        &[4 * nh, nh],
        transpose(get("lstm.w_hh"), nh, 4 * nh),
    );
    push(
        &mut out,
        "lstm.bias_ih_l0",
        &[4 * nh],
        get("lstm.b_ih").to_vec(),
    );
    push(
        &mut out,
        "lstm.bias_hh_l0",
        &[4 * nh],
        get("lstm.b_hh").to_vec(),
    );
    push(
        &mut out,
        "proj.0.weight",
        &[NU, nh],
        transpose(get("head.w"), nh, NU),
    );
    push(&mut out, "proj.0.bias", &[NU], get("head.b").to_vec());
    push(&mut out, "stats.mean", &[6], mean.to_vec());
    push(&mut out, "stats.std", &[6], std.to_vec());
    out
}
