//! PyTorch's default initialisation for a model before training (a small stand-in for
//! `tfstl init` on branch `fw`, which uses the same rules).
//!
//! `Linear` weights and biases ~ U(−1/√fan_in, 1/√fan_in) (the init nets' first layer reads
//! `[code, x0]`: fan_in = NE + 4); every LSTM tensor ~ U(−1/√NH, 1/√NH); convolutions
//! U(−1/√(C_in·K²), 1/√(C_in·K²)); BatchNorm weight 1, bias 0, running mean 0, variance 1.
//! Values are drawn tensor by tensor in blob order from one [`Rng`] stream.

use tfstl::model::{ModelParams, NX};
use tfstl::nn::ParamSet;
use tfstl::rng::Rng;
use tfstl::weights::EncoderLayout;
use tfstl::weights::tensors::{HEAD, INIT, LSTM, head_shapes, init_shapes, lstm_shapes};

/// Tensor names of a model in [`ParamSet`] order.
pub fn names<EP: EncoderLayout>() -> Vec<&'static str> {
    let mut v = EP::names().to_vec();
    v.extend_from_slice(&INIT);
    v.extend_from_slice(&LSTM);
    v.extend_from_slice(&HEAD);
    v
}

/// Tensor shapes of a model in [`ParamSet`] order.
pub fn shapes<EP: EncoderLayout>(ne: usize, nh: usize) -> Vec<Vec<u32>> {
    let mut v: Vec<Vec<u32>> = EP::shapes().iter().map(|s| s.to_vec()).collect();
    v.extend(init_shapes(ne, nh).iter().map(|s| s.to_vec()));
    v.extend(lstm_shapes(nh).iter().map(|s| s.to_vec()));
    v.extend(head_shapes(nh).iter().map(|s| s.to_vec()));
    v
}

/// `None`: a constant; `Some(b)`: uniform on `[−b, b)`.
fn bound(
    name: &str,
    names: &[&str],
    shapes: &[Vec<u32>],
    nh: usize,
    ne: usize,
) -> Result<f32, f32> {
    let inv_sqrt = |n: usize| Ok(1.0 / (n.max(1) as f32).sqrt());
    let shape_of = |n: &str| {
        names
            .iter()
            .position(|m| *m == n)
            .map(|i| shapes[i].iter().map(|&d| d as usize).collect::<Vec<_>>())
            .unwrap_or_default()
    };
    match name {
        "cnn.bn.weight" | "cnn.bn.var" => Err(1.0),
        "cnn.bn.bias" | "cnn.bn.mean" => Err(0.0),
        n if n.starts_with("cnn.conv1.") => inv_sqrt(shape_of("cnn.conv1.w")[1..].iter().product()),
        n if n.starts_with("cnn.conv2.") => inv_sqrt(shape_of("cnn.conv2.w").iter().product()),
        n if n.starts_with("lstm.") => inv_sqrt(nh),
        n if n.starts_with("init.") && n.contains(".l0.") => inv_sqrt(ne + NX),
        n => {
            let layer = n.rsplit_once('.').map_or(n, |(l, _)| l);
            inv_sqrt(
                shape_of(&format!("{layer}.w"))
                    .first()
                    .copied()
                    .unwrap_or(1),
            )
        }
    }
}

/// Fills `p` with PyTorch's defaults from `rng`.
pub fn pytorch_default<EP: EncoderLayout, const NH: usize, const NE: usize>(
    p: &mut ModelParams<EP, NH, NE>,
    rng: &mut Rng,
) {
    let names = names::<EP>();
    let shapes = shapes::<EP>(NE, NH);
    for (i, name) in names.iter().enumerate() {
        let rule = bound(name, &names, &shapes, NH, NE);
        for v in p.tensor_mut(i) {
            *v = match rule {
                Ok(b) => -b + 2.0 * b * rng.uniform(),
                Err(c) => c,
            };
        }
    }
}
