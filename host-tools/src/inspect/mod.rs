//! `tfstl inspect W.tfw`: what a blob holds and what a firmware needs to run it.

mod describe;
mod probe;

use crate::spec::print;
use crate::tfw::shape::cnn_sides;
use crate::tfw::{EncoderShape, OwnedProvenance, TfwFile};
use describe::{describe_map, describe_term};
use serde::Serialize;
use std::io::Write;
use tfstl::adapt::AdaptConfig;
use tfstl::controller::controller_state_bytes;
use tfstl::dynamics::Bicycle;
use tfstl::encoder::{cnn_scratch_bytes, init_state_tape_bytes, mlp_encoder_tape_bytes};
use tfstl::footprint::{Abi, Shape};
use tfstl::model::{NU, NX, model_config_bytes};
use tfstl::robustness::trajectory_buffers_bytes;
use tfstl::rollout::tape_bytes;

/// A checksum and whether it matched.
#[derive(Clone, Debug, Serialize)]
pub struct Crc {
    /// Stored in the header.
    pub stored: String,
    /// Computed over the covered bytes.
    pub computed: String,
    /// Equal.
    pub ok: bool,
}

/// One signal.
#[derive(Clone, Debug, Serialize)]
pub struct SignalInfo {
    /// Name.
    pub name: String,
    /// The map at the zero environment, in words.
    pub map: String,
}

/// A controller state's size in one tape layout.
#[derive(Clone, Debug, Serialize)]
pub struct StateRam {
    /// Tape checkpoints `S` (0: every LSTM state of a rollout is kept).
    pub checkpoints: usize,
    /// LSTM states per tape segment `L`.
    pub segment: usize,
    /// `ControllerState<4, 2, NH, T, T+1, M, NS, CAP, S, L>` (one tape, no gate tape).
    pub controller_state: usize,
    /// Of which the rollout tape.
    pub tape: usize,
    /// Of which the robustness buffers.
    pub robustness_buffers: usize,
    /// The state, the configuration and the reset scratch added up (nothing overlaid).
    pub total: usize,
}

/// RAM a firmware needs for this blob: the runtime's buffers sized for a 32-bit target (the
/// Cortex-M4F) at the blob's own capacities, from the runtime's `const fn` sizes. Static
/// buffers only: the stack, the code and the firmware's other statics come on top.
#[derive(Clone, Debug, Serialize)]
pub struct Ram {
    /// Horizon `T` of the state types.
    pub horizon: usize,
    /// Disturbance samples `M` (`--samples`, default the blob's adaptation samples).
    pub samples: usize,
    /// Formula nodes `CAP` (the blob's).
    pub nodes: usize,
    /// Signals `NS` (the blob's).
    pub signals: usize,
    /// Signal-template terms `NT` (the blob's).
    pub terms: usize,
    /// With the full tape: every LSTM state of a rollout kept.
    pub full_tape: StateRam,
    /// With a checkpointed tape of `S` checkpoints of `L` states (`L = ⌈√(T+1)⌉`, the
    /// firmware's layout): one more LSTM evaluation per backward step, the same bits.
    pub checkpointed_tape: StateRam,
    /// The decoded configuration (`ModelConfig<CAP, NS, NT>`; the weights stay in flash).
    pub model_config: usize,
    /// `InitStateTape<NH>`, used by `reset` only.
    pub init_tape: usize,
    /// The encoder's scratch, used by `reset` only.
    pub encoder_scratch: usize,
    /// The CNN's input image as `u8` (0 for the MLP).
    pub image_u8: usize,
}

/// Flash a firmware needs for this blob.
#[derive(Clone, Debug, Serialize)]
pub struct Flash {
    /// The blob itself.
    pub blob: usize,
    /// About the code.
    pub note: String,
}

/// Everything `inspect` reports.
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// The path.
    pub file: String,
    /// Size in bytes.
    pub bytes: usize,
    /// Format version.
    pub version: u16,
    /// Body length.
    pub body_len: u32,
    /// Header CRC (bytes 0..40).
    pub header_crc: Crc,
    /// Body CRC.
    pub body_crc: Crc,
    /// State, control, hidden sizes.
    pub nx: u16,
    /// Control dimension.
    pub nu: u16,
    /// Hidden size.
    pub nh: u16,
    /// Horizon.
    pub horizon: u16,
    /// Encoder, in words.
    pub encoder: String,
    /// Encoder kind (`mlp` or `cnn`).
    pub encoder_kind: &'static str,
    /// Encoder input: parameters (MLP) or channels (CNN).
    pub encoder_input: u16,
    /// Image side (CNN) or 0.
    pub image_side: u16,
    /// Code length.
    pub code: u16,
    /// The spec, printed with the blob's signal names.
    pub spec: String,
    /// Formula nodes.
    pub formula_nodes: usize,
    /// Formula depth.
    pub formula_depth: usize,
    /// Samples the spec looks ahead (`None`: unbounded).
    pub formula_horizon: Option<u32>,
    /// Environment parameters the signal template reads.
    pub env_dim: u16,
    /// Signals.
    pub signals: Vec<SignalInfo>,
    /// Signal-template terms, in words.
    pub template_terms: Vec<String>,
    /// The plant.
    pub dynamics: Bicycle,
    /// LSTM input mean.
    pub input_mean: [f32; 4],
    /// LSTM input std.
    pub input_std: [f32; 4],
    /// Control mean.
    pub control_mean: [f32; 2],
    /// Control std.
    pub control_std: [f32; 2],
    /// Adaptation defaults.
    pub adapt: AdaptConfig,
    /// Parameters per part.
    pub parameters: Vec<(String, usize)>,
    /// All parameters.
    pub parameters_total: usize,
    /// Provenance.
    pub provenance: OwnedProvenance,
    /// Flash.
    pub flash: Flash,
    /// RAM.
    pub ram: Ram,
    /// Typed decode in this build: `ok`, the error, or why the shape is not supported.
    pub typed_decode: String,
}

/// The report for `f`; `samples` overrides the blob's adaptation sample count.
pub fn report(f: &TfwFile, path: &str, samples: Option<usize>) -> Report {
    let c = &f.config;
    let k = f.header.key;
    let names = f.signal_names();
    let stored_hcrc = u32::from_le_bytes([f.bytes[40], f.bytes[41], f.bytes[42], f.bytes[43]]);
    let hcrc = crate::tfw::crc32(&f.bytes[..40]);
    let m = samples.unwrap_or(c.adapt.samples as usize).max(1);
    let ram = ram(f, m);
    let nodes = c.formula.len();
    let ns = c.signals.base.len();
    let params: Vec<(String, usize)> = f
        .shape
        .param_counts()
        .into_iter()
        .map(|(n, c)| (n.to_owned(), c))
        .collect();
    Report {
        file: path.to_owned(),
        bytes: f.bytes.len(),
        version: f.header.version,
        body_len: f.header.body_len,
        header_crc: Crc {
            stored: format!("{stored_hcrc:08x}"),
            computed: format!("{hcrc:08x}"),
            ok: stored_hcrc == hcrc,
        },
        body_crc: Crc {
            stored: format!("{:08x}", f.header.body_crc),
            computed: format!("{:08x}", f.body_crc),
            ok: f.header.body_crc == f.body_crc,
        },
        nx: k.nx,
        nu: k.nu,
        nh: k.nh,
        horizon: k.horizon,
        encoder: f.shape.encoder.describe(),
        encoder_kind: match f.shape.encoder {
            EncoderShape::Mlp { .. } => "mlp",
            EncoderShape::Cnn { .. } => "cnn",
        },
        encoder_input: k.env_in,
        image_side: k.image,
        code: k.code,
        spec: print(&c.formula, &names),
        formula_nodes: nodes,
        formula_depth: c.formula.depth(),
        formula_horizon: c.formula.horizon(),
        env_dim: c.env_dim,
        signals: (0..ns)
            .map(|i| SignalInfo {
                name: names[i].clone(),
                map: c.signals.base.map(i).map_or_else(String::new, describe_map),
            })
            .collect(),
        template_terms: c
            .signals
            .terms
            .iter()
            .map(|t| describe_term(t, &names))
            .collect(),
        dynamics: c.dynamics,
        input_mean: c.input.mean,
        input_std: c.input.std,
        control_mean: c.controls.mean,
        control_std: c.controls.std,
        adapt: c.adapt,
        parameters_total: params.iter().map(|p| p.1).sum(),
        parameters: params,
        provenance: f.provenance.clone(),
        flash: Flash {
            blob: f.bytes.len(),
            note: "plus the firmware's code (runtime, controller and adaptation), not included here: measure the built firmware's .text".into(),
        },
        ram,
        typed_decode: probe::probe(f),
    }
}

/// The RAM figures of `f` with `m` disturbance samples.
fn ram(f: &TfwFile, m: usize) -> Ram {
    let c = &f.config;
    let abi = Abi::BITS32;
    let (t, nh) = (c.horizon as usize, f.shape.nh);
    let (nodes, ns, nt) = (c.formula.len(), c.signals.base.len(), c.signals.terms.len());
    let model_config = model_config_bytes(abi, nodes, ns, nt);
    let init_tape = init_state_tape_bytes(nh);
    let (encoder_scratch, image_u8) = match f.shape.encoder {
        EncoderShape::Mlp { ne, .. } => (mlp_encoder_tape_bytes(ne), 0),
        EncoderShape::Cnn {
            channels,
            c1,
            k,
            side,
            ..
        } => {
            let (s1, sp) = cnn_sides(side, k).map_or((0, 0), |(s1, sp, _)| (s1, sp));
            (cnn_scratch_bytes(c1, s1, sp), channels * side * side)
        }
    };
    let rest = model_config + init_tape + encoder_scratch + image_u8;
    let state = |shape: Shape| {
        let controller_state = controller_state_bytes(abi, &shape);
        StateRam {
            checkpoints: shape.s,
            segment: shape.l,
            controller_state,
            tape: tape_bytes(abi, &shape),
            robustness_buffers: trajectory_buffers_bytes(&shape),
            total: controller_state.saturating_add(rest),
        }
    };
    let shape = Shape::new(NX, NU, nh, t, m, ns, nodes);
    let segment = shape.n.isqrt() + usize::from(shape.n.isqrt().pow(2) < shape.n);
    let checkpoints = shape.n.div_ceil(segment.max(1));
    Ram {
        horizon: t,
        samples: m,
        nodes,
        signals: ns,
        terms: nt,
        full_tape: state(shape),
        checkpointed_tape: state(shape.with_checkpoints(checkpoints, segment)),
        model_config,
        init_tape,
        encoder_scratch,
        image_u8,
    }
}

fn kib(n: usize) -> String {
    if n >= 1024 {
        format!("{n} bytes ({:.1} KiB)", n as f64 / 1024.0)
    } else {
        format!("{n} bytes")
    }
}

fn floats(v: &[f32]) -> String {
    let s: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
    format!("[{}]", s.join(", "))
}

/// Writes the report as text.
pub fn write_text(r: &Report, out: &mut dyn Write) -> std::io::Result<()> {
    let ok = |c: &Crc| if c.ok { "ok" } else { "MISMATCH" };
    writeln!(out, "file          {}, {}", r.file, kib(r.bytes))?;
    writeln!(
        out,
        "format        version {}, header 48 bytes, body {} bytes",
        r.version, r.body_len
    )?;
    writeln!(
        out,
        "header CRC    {} {} (bytes 0..40)",
        r.header_crc.stored,
        ok(&r.header_crc)
    )?;
    writeln!(
        out,
        "body CRC      {} {}",
        r.body_crc.stored,
        ok(&r.body_crc)
    )?;
    writeln!(
        out,
        "shapes        NX {}, NU {}, NH {}, horizon T {}, code NE {}",
        r.nx, r.nu, r.nh, r.horizon, r.code
    )?;
    writeln!(out, "encoder       {}", r.encoder)?;
    writeln!(out, "spec          {}", r.spec)?;
    let h = r
        .formula_horizon
        .map_or("unbounded".to_owned(), |h| h.to_string());
    writeln!(
        out,
        "              {} nodes, depth {}, horizon {h}",
        r.formula_nodes, r.formula_depth
    )?;
    writeln!(
        out,
        "signals       {} (environment parameters: {})",
        r.signals.len(),
        r.env_dim
    )?;
    for s in &r.signals {
        writeln!(out, "  {:<12} {}", s.name, s.map)?;
    }
    writeln!(out, "template      {} terms", r.template_terms.len())?;
    for t in &r.template_terms {
        writeln!(out, "  {t}")?;
    }
    let d = &r.dynamics;
    writeln!(
        out,
        "dynamics      bicycle l_r {} l_f {} dt {} V [{}, {}] a [{}, {}] δ [{}, {}] disturbance std {}",
        d.l_r,
        d.l_f,
        d.dt,
        d.v_min,
        d.v_max,
        d.u_min[0],
        d.u_max[0],
        d.u_min[1],
        d.u_max[1],
        floats(&d.disturbance_std)
    )?;
    writeln!(
        out,
        "standardise   state mean {} std {}",
        floats(&r.input_mean),
        floats(&r.input_std)
    )?;
    writeln!(
        out,
        "              control mean {} std {}",
        floats(&r.control_mean),
        floats(&r.control_std)
    )?;
    writeln!(out, "adaptation    {}", describe::describe_adapt(&r.adapt))?;
    let parts: Vec<String> = r
        .parameters
        .iter()
        .map(|(n, c)| format!("{n} {c}"))
        .collect();
    writeln!(
        out,
        "parameters    {} total: {}",
        r.parameters_total,
        parts.join(", ")
    )?;
    let p = &r.provenance;
    writeln!(out, "provenance    producer: {}", p.producer)?;
    writeln!(out, "              source: {}", p.source)?;
    writeln!(out, "              seed {}, created {}", p.seed, p.created)?;
    writeln!(out, "              note: {}", p.note)?;
    writeln!(
        out,
        "flash         blob {}, {}",
        kib(r.flash.blob),
        r.flash.note
    )?;
    let m = &r.ram;
    writeln!(
        out,
        "RAM           the runtime's buffers on a 32-bit target (Cortex-M4F) for T = {}, M = {} samples, CAP = {} nodes, NS = {} signals, NT = {} terms; static buffers only (stack, code and other statics come on top), nothing overlaid:",
        m.horizon, m.samples, m.nodes, m.signals, m.terms
    )?;
    for (what, st) in [
        (
            "full tape (every LSTM state of a rollout kept, 1 tape, no gate tape)".to_owned(),
            &m.full_tape,
        ),
        (
            format!(
                "checkpointed tape ({} checkpoints of {} LSTM states, the firmware's layout)",
                m.checkpointed_tape.checkpoints, m.checkpointed_tape.segment
            ),
            &m.checkpointed_tape,
        ),
    ] {
        writeln!(
            out,
            "  controller state, {what}: {}",
            kib(st.controller_state)
        )?;
        writeln!(out, "    of which tape    {}", kib(st.tape))?;
        writeln!(out, "    robustness bufs  {}", kib(st.robustness_buffers))?;
    }
    writeln!(out, "  model config       {}", kib(m.model_config))?;
    writeln!(
        out,
        "  reset scratch      init tape {}, encoder {}{}",
        kib(m.init_tape),
        kib(m.encoder_scratch),
        if m.image_u8 > 0 {
            format!(", image (u8) {}", kib(m.image_u8))
        } else {
            String::new()
        }
    )?;
    writeln!(
        out,
        "  total              full tape {}, checkpointed tape {}",
        kib(m.full_tape.total),
        kib(m.checkpointed_tape.total)
    )?;
    writeln!(out, "typed decode  {}", r.typed_decode)?;
    Ok(())
}
