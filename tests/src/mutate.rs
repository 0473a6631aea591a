//! Hostile blobs for decoder tests: an owned mirror of the body that can hold what the typed
//! body cannot (invalid formulas, bad signal maps, odd tensors), a writer for it that keeps
//! tensor data aligned and the CRCs right, and seeded mutations — raw (CRCs left alone) and
//! structure-aware (CRCs repaired).

use serde::{Deserialize, Serialize};
use tfstl::adapt::AdaptConfig;
use tfstl::dynamics::Bicycle;
use tfstl::optim::Optimizer;
use tfstl::rng::Rng;
use tfstl::stl::{Cmp, EnvTerm, Interval, MapField, Mode, Node, SignalMap};
use tfstl::weights::{Body, HEADER_LEN, Header, ShapeKey, TENSOR_ALIGN, VERSION};

/// The configuration with plain vectors where the runtime has checked containers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawConfig {
    /// Plant.
    pub dynamics: Bicycle,
    /// Input mean.
    pub input_mean: [f32; 4],
    /// Input std.
    pub input_std: [f32; 4],
    /// Control mean.
    pub control_mean: [f32; 2],
    /// Control std.
    pub control_std: [f32; 2],
    /// Horizon.
    pub horizon: u16,
    /// Environment parameters.
    pub env_dim: u16,
    /// Formula nodes (unchecked).
    pub formula: Vec<Node>,
    /// Signal names (unchecked).
    pub names: Vec<String>,
    /// Signal maps (unchecked).
    pub maps: Vec<SignalMap>,
    /// Template terms (unchecked).
    pub terms: Vec<EnvTerm>,
    /// Adaptation.
    pub adapt: AdaptConfig,
}

/// Provenance, owned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RawProv {
    /// Producer.
    pub producer: String,
    /// Source.
    pub source: String,
    /// Seed.
    pub seed: u64,
    /// Date.
    pub created: String,
    /// Note.
    pub note: String,
}

/// A tensor, owned, data as raw bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct RawTensor {
    /// Name.
    pub name: String,
    /// Shape.
    pub shape: Vec<u32>,
    /// Little-endian bytes.
    pub data: Vec<u8>,
}

/// A whole blob, owned and editable.
#[derive(Clone, Debug, PartialEq)]
pub struct RawBlob {
    /// Header shape key.
    pub key: ShapeKey,
    /// Configuration.
    pub config: RawConfig,
    /// Provenance.
    pub prov: RawProv,
    /// Tensors.
    pub tensors: Vec<RawTensor>,
}

// The postcard layout of `SignalTemplate` is `{ base: { names, maps }, terms }`: the mirror
// serialises its flat fields in that order.
#[derive(Serialize)]
struct WireConfig<'a> {
    dynamics: &'a Bicycle,
    input_mean: &'a [f32; 4],
    input_std: &'a [f32; 4],
    control_mean: &'a [f32; 2],
    control_std: &'a [f32; 2],
    horizon: u16,
    env_dim: u16,
    formula: &'a [Node],
    signals: ((&'a [String], &'a [SignalMap]), &'a [EnvTerm]),
    adapt: &'a AdaptConfig,
}

fn varint(out: &mut Vec<u8>, mut v: usize) {
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return;
        }
        out.push(b | 0x80);
    }
}

/// CRC-32/ISO-HDLC.
pub fn crc32(b: &[u8]) -> u32 {
    crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(b)
}

impl RawBlob {
    /// Parses a valid blob (panics otherwise: for seeds only).
    pub fn parse<const CAP: usize, const NS: usize, const NT: usize>(bytes: &[u8]) -> RawBlob {
        let h = Header::parse(bytes).expect("seed header");
        let b: Body<CAP, NS, NT> = postcard::from_bytes(&bytes[HEADER_LEN..]).expect("seed body");
        let c = &b.config;
        let base = &c.signals.base;
        RawBlob {
            key: h.key,
            config: RawConfig {
                dynamics: c.dynamics,
                input_mean: c.input_mean,
                input_std: c.input_std,
                control_mean: c.control_mean,
                control_std: c.control_std,
                horizon: c.horizon,
                env_dim: c.env_dim,
                formula: c.formula.nodes().to_vec(),
                names: (0..base.len())
                    .map(|i| base.name(i).unwrap().to_owned())
                    .collect(),
                maps: (0..base.len()).map(|i| *base.map(i).unwrap()).collect(),
                terms: c.signals.terms.to_vec(),
                adapt: c.adapt,
            },
            prov: RawProv {
                producer: b.provenance.producer.into(),
                source: b.provenance.source.into(),
                seed: b.provenance.seed,
                created: b.provenance.created.into(),
                note: b.provenance.note.into(),
            },
            tensors: b
                .tensors
                .iter()
                .map(|t| RawTensor {
                    name: t.name.into(),
                    shape: t.shape.to_vec(),
                    data: t.data.to_vec(),
                })
                .collect(),
        }
    }

    /// Sets the key's body-derived fields (horizon, nodes, signals, terms) from the body.
    pub fn sync_key(&mut self) {
        let c = &self.config;
        self.key.horizon = c.horizon;
        self.key.nodes = c.formula.len() as u16;
        self.key.signals = c.names.len() as u16;
        self.key.terms = c.terms.len() as u16;
    }

    /// The blob bytes: postcard body with aligned tensor data, correct length and CRCs.
    pub fn write(&self) -> Vec<u8> {
        let c = &self.config;
        let wire = WireConfig {
            dynamics: &c.dynamics,
            input_mean: &c.input_mean,
            input_std: &c.input_std,
            control_mean: &c.control_mean,
            control_std: &c.control_std,
            horizon: c.horizon,
            env_dim: c.env_dim,
            formula: &c.formula,
            signals: ((&c.names, &c.maps), &c.terms),
            adapt: &c.adapt,
        };
        let mut body = postcard::to_allocvec(&wire).expect("config");
        body.extend(postcard::to_allocvec(&self.prov).expect("provenance"));
        varint(&mut body, self.tensors.len());
        for t in &self.tensors {
            body.extend(postcard::to_allocvec(&t.name).expect("name"));
            body.extend(postcard::to_allocvec(&t.shape).expect("shape"));
            let mut len = Vec::new();
            varint(&mut len, t.data.len());
            let at = HEADER_LEN + body.len() + 1 + len.len();
            let p = (TENSOR_ALIGN - at % TENSOR_ALIGN) % TENSOR_ALIGN;
            body.push(p as u8);
            body.extend(std::iter::repeat_n(0u8, p));
            body.extend(len);
            body.extend(&t.data);
        }
        with_body(&self.key, &body)
    }
}

/// A header for `key` and `body` (length and both CRCs right) followed by `body`.
pub fn with_body(key: &ShapeKey, body: &[u8]) -> Vec<u8> {
    let h = Header {
        version: VERSION,
        key: *key,
        body_len: body.len() as u32,
        body_crc: crc32(body),
    };
    let mut out = h.to_bytes().to_vec();
    out.extend_from_slice(body);
    out
}

fn pick<'a, T>(rng: &mut Rng, v: &'a [T]) -> &'a T {
    &v[rng.next_u32() as usize % v.len()]
}

fn below(rng: &mut Rng, n: usize) -> usize {
    if n == 0 {
        0
    } else {
        rng.next_u32() as usize % n
    }
}

/// A float from the values decoders trip over, or an ordinary one.
pub fn nasty_f32(rng: &mut Rng) -> f32 {
    let v = [
        f32::NAN,
        f32::INFINITY,
        f32::NEG_INFINITY,
        0.0,
        -0.0,
        -1.0,
        1.0,
        f32::MIN_POSITIVE,
        1e-45,
        1e30,
        -1e30,
        f32::MAX,
        0.5,
    ];
    if rng.next_u32().is_multiple_of(4) {
        rng.uniform_in(-50.0, 50.0)
    } else {
        *pick(rng, &v)
    }
}

fn node(rng: &mut Rng, len: usize) -> Node {
    let k = |rng: &mut Rng| below(rng, len + 3) as u16;
    let iv = |rng: &mut Rng| {
        let a = below(rng, 70) as u32;
        let b = match rng.next_u32() % 3 {
            0 => None,
            1 => Some(a + below(rng, 30) as u32),
            _ => Some(below(rng, 70) as u32),
        };
        Interval { a, b }
    };
    match rng.next_u32() % 8 {
        0 => Node::Pred {
            signal: below(rng, 8) as u16,
            cmp: *pick(rng, &[Cmp::Lt, Cmp::Le, Cmp::Gt, Cmp::Ge]),
            c: nasty_f32(rng),
        },
        1 => Node::Not(k(rng)),
        2 => Node::And(k(rng), k(rng)),
        3 => Node::Or(k(rng), k(rng)),
        4 => Node::Implies(k(rng), k(rng)),
        5 => Node::Eventually(iv(rng), k(rng)),
        6 => Node::Always(iv(rng), k(rng)),
        _ => Node::Until(iv(rng), k(rng), k(rng)),
    }
}

fn map(rng: &mut Rng) -> SignalMap {
    let ix = |rng: &mut Rng| below(rng, 7) as u8;
    match rng.next_u32() % 4 {
        0 => SignalMap::Component { index: ix(rng) },
        1 => SignalMap::Circle {
            x: ix(rng),
            y: ix(rng),
            centre: [nasty_f32(rng), nasty_f32(rng)],
            radius: nasty_f32(rng),
        },
        2 => SignalMap::Box {
            x: ix(rng),
            y: ix(rng),
            lo: [nasty_f32(rng), nasty_f32(rng)],
            hi: [nasty_f32(rng), nasty_f32(rng)],
        },
        _ => SignalMap::Affine {
            weights: core::array::from_fn(|_| {
                if rng.next_u32().is_multiple_of(3) {
                    nasty_f32(rng)
                } else {
                    0.0
                }
            }),
            bias: nasty_f32(rng),
        },
    }
}

fn config_floats(c: &mut RawConfig) -> Vec<&mut f32> {
    let d = &mut c.dynamics;
    let mut v: Vec<&mut f32> = vec![
        &mut d.l_r,
        &mut d.l_f,
        &mut d.dt,
        &mut d.v_min,
        &mut d.v_max,
    ];
    v.extend(d.u_min.iter_mut());
    v.extend(d.u_max.iter_mut());
    v.extend(d.disturbance_std.iter_mut());
    v.extend(c.input_mean.iter_mut());
    v.extend(c.input_std.iter_mut());
    v.extend(c.control_mean.iter_mut());
    v.extend(c.control_std.iter_mut());
    match &mut c.adapt.optimizer {
        Optimizer::Adam(a) => v.extend([
            &mut a.lr,
            &mut a.beta1,
            &mut a.beta2,
            &mut a.eps,
            &mut a.weight_decay,
        ]),
        Optimizer::Sgd(s) => v.extend([&mut s.lr, &mut s.momentum, &mut s.weight_decay]),
    }
    if let Mode::Smooth { beta } = &mut c.adapt.mode {
        v.push(beta);
    }
    for t in &mut c.terms {
        v.push(&mut t.coeff);
    }
    v
}

const NAMES: [&str; 12] = [
    "lstm.w_ih",
    "lstm.w_hh",
    "lstm.b_ih",
    "head.w",
    "head.b",
    "enc.l0.w",
    "cnn.conv1.w",
    "cnn.bn.var",
    "init.h.l0.wa",
    "init.c.l2.b",
    "",
    "junk",
];

/// One structure-aware edit of the body or header (the writer repairs length and CRCs).
pub fn mutate_structure(rng: &mut Rng, b: &mut RawBlob) {
    let c = &mut b.config;
    let nt = b.tensors.len();
    match rng.next_u32() % 26 {
        0..=2 => {
            let mut f = config_floats(c);
            let i = below(rng, f.len());
            *f[i] = nasty_f32(rng);
        }
        3 => c.horizon = *pick(rng, &[0, 1, 54, 56, u16::MAX]),
        4 => c.env_dim = *pick(rng, &[0, 2, 7, 300]),
        5 => {
            let i = below(rng, c.formula.len());
            let n = node(rng, c.formula.len());
            if let Some(slot) = c.formula.get_mut(i) {
                *slot = n;
            }
        }
        6 => {
            let n = node(rng, c.formula.len());
            c.formula.push(n);
        }
        7 => {
            if !c.formula.is_empty() {
                let i = below(rng, c.formula.len());
                c.formula.remove(i);
            }
        }
        8 => {
            let i = below(rng, c.maps.len());
            let m = map(rng);
            if let Some(slot) = c.maps.get_mut(i) {
                *slot = m;
            }
        }
        9 => {
            let name = pick(rng, &["", "V", "d_cov", "a_name_longer_than_16", "x"]).to_string();
            let i = below(rng, c.names.len());
            if let Some(slot) = c.names.get_mut(i) {
                *slot = name;
            }
        }
        10 => {
            c.names.push(format!("s{}", below(rng, 4)));
            let m = map(rng);
            c.maps.push(m);
        }
        11 => {
            if !c.maps.is_empty() {
                c.maps.pop();
            }
        }
        12 => c.terms.push(EnvTerm {
            signal: below(rng, 8) as u8,
            field: *pick(
                rng,
                &[
                    MapField::CentreX,
                    MapField::Radius,
                    MapField::LoX,
                    MapField::Bias,
                    MapField::HiY,
                ],
            ),
            env: below(rng, 3) as u8,
            coeff: nasty_f32(rng),
        }),
        13 => {
            c.adapt.samples = *pick(rng, &[0, 1, 5, u16::MAX]);
            c.adapt.max_steps = *pick(rng, &[0, 1, 255]);
        }
        14 => {
            c.adapt.mode = Mode::Smooth {
                beta: nasty_f32(rng),
            }
        }
        15 if nt > 0 => {
            b.tensors.remove(below(rng, nt));
        }
        16 if nt > 0 => {
            let t = b.tensors[below(rng, nt)].clone();
            b.tensors.push(t);
        }
        17 if nt > 0 => {
            let i = below(rng, nt);
            b.tensors[i].name = pick(rng, &NAMES).to_string();
        }
        18 if nt > 0 => {
            let i = below(rng, nt);
            let rank = below(rng, 6);
            b.tensors[i].shape = (0..rank).map(|_| below(rng, 70) as u32).collect();
        }
        19 if nt > 0 => {
            let i = below(rng, nt);
            let n = b.tensors[i].data.len();
            let cut = 1 + below(rng, 8.min(n.max(1)));
            b.tensors[i].data.truncate(n.saturating_sub(cut));
        }
        20 if nt > 0 => {
            let i = below(rng, nt);
            let n = 1 + below(rng, 8);
            b.tensors[i].data.extend(std::iter::repeat_n(0x3f, n));
        }
        21 if nt > 0 => {
            let i = below(rng, nt);
            let n = b.tensors[i].data.len() / 4;
            if n > 0 {
                let j = below(rng, n) * 4;
                let v = *pick(rng, &[f32::NAN, f32::INFINITY, f32::MAX, -f32::MAX, 1e30]);
                b.tensors[i].data[j..j + 4].copy_from_slice(&v.to_le_bytes());
            }
        }
        22 if nt > 1 => {
            let (i, j) = (below(rng, nt), below(rng, nt));
            b.tensors.swap(i, j);
        }
        23 => b.tensors.push(RawTensor {
            name: pick(rng, &NAMES).to_string(),
            shape: vec![below(rng, 5) as u32],
            data: vec![0; 4 * below(rng, 5)],
        }),
        24 => {
            let k = &mut b.key;
            let v = *pick(rng, &[0u16, 1, 3, 4, 5, 64, 128, 480, u16::MAX]);
            match rng.next_u32() % 10 {
                0 => k.nx = v,
                1 => k.nu = v,
                2 => k.nh = v,
                3 => k.horizon = v,
                4 => k.encoder = v as u8,
                5 => k.env_in = v,
                6 => k.image = v,
                7 => k.code = v,
                8 => k.nodes = v,
                _ => k.signals = v,
            }
        }
        _ => {
            b.prov.note = "é".repeat(below(rng, 40));
        }
    }
}

/// One byte-level edit of `v`.
fn edit_bytes(rng: &mut Rng, v: &mut Vec<u8>) {
    let n = v.len();
    match rng.next_u32() % 6 {
        0 if n > 0 => {
            let i = below(rng, n);
            v[i] ^= 1 << (rng.next_u32() % 8);
        }
        1 if n > 0 => {
            let i = below(rng, n);
            v[i] ^= 1 + (rng.next_u32() % 255) as u8;
        }
        2 => {
            let i = below(rng, n + 1);
            let k = 1 + below(rng, 16);
            let bytes: Vec<u8> = (0..k).map(|_| rng.next_u32() as u8).collect();
            v.splice(i..i, bytes);
        }
        3 if n > 0 => {
            let i = below(rng, n);
            let k = 1 + below(rng, 16.min(n - i));
            v.drain(i..i + k);
        }
        4 if n > 0 => v.truncate(below(rng, n)),
        _ => {
            let k = 1 + below(rng, 64);
            v.extend((0..k).map(|_| rng.next_u32() as u8));
        }
    }
}

/// Raw damage: bit flips, byte changes, insertions, deletions, truncation, extension and an
/// inflated length field, CRCs left alone. Always differs from `blob`.
pub fn mutate_raw(rng: &mut Rng, blob: &[u8]) -> Vec<u8> {
    loop {
        let mut v = blob.to_vec();
        for _ in 0..1 + below(rng, 3) {
            if rng.next_u32().is_multiple_of(8) && v.len() >= HEADER_LEN {
                // Inflate (or shrink) the body length field without fixing the CRC.
                let len = u32::from_le_bytes([v[32], v[33], v[34], v[35]]);
                let d = 1 + below(rng, 1 << 20) as u32;
                let new = if rng.next_u32().is_multiple_of(2) {
                    len.wrapping_add(d)
                } else {
                    len.wrapping_sub(d)
                };
                v[32..36].copy_from_slice(&new.to_le_bytes());
            } else {
                edit_bytes(rng, &mut v);
            }
        }
        if v != blob {
            return v;
        }
    }
}

/// Byte-level damage to the body only, then length and CRCs repaired.
pub fn mutate_body_repaired(rng: &mut Rng, blob: &[u8]) -> Vec<u8> {
    let key = Header::parse(blob).expect("seed").key;
    let mut body = blob[HEADER_LEN..].to_vec();
    for _ in 0..1 + below(rng, 3) {
        edit_bytes(rng, &mut body);
    }
    with_body(&key, &body)
}

/// A header field changed (version, shape key, body length), header CRC repaired.
pub fn mutate_header_repaired(rng: &mut Rng, blob: &[u8]) -> Vec<u8> {
    let mut h = Header::parse(blob).expect("seed");
    let v = *pick(rng, &[0u16, 1, 2, 3, 4, 8, 55, 64, 480, 1000, u16::MAX]);
    match rng.next_u32() % 13 {
        0 => h.version = v,
        1 => h.key.nx = v,
        2 => h.key.nu = v,
        3 => h.key.nh = v,
        4 => h.key.horizon = v,
        5 => h.key.encoder = v as u8,
        6 => h.key.env_in = v,
        7 => h.key.image = v,
        8 => h.key.code = v,
        9 => h.key.nodes = v,
        10 => h.key.signals = v,
        11 => h.key.terms = v,
        _ => h.body_len = h.body_len.wrapping_add(u32::from(v)),
    }
    let mut out = h.to_bytes().to_vec();
    out.extend_from_slice(&blob[HEADER_LEN..]);
    out
}
