//! Checking a [`TaskFile`] and building the runtime objects from it. Every rejection names the
//! key and what is wrong with it.

use super::file::{RegionFile, SignalFile, TaskFile};
use super::region::{Move, Region, Shape, parse_field};
use super::{Channel, DriverRoles, NX, Task, TaskError, World};
use crate::caps::{TASK_CAP, TASK_ENV, TASK_MAX_HORIZON, TASK_NS, TASK_NT};
use crate::spec::{SignalNames, parse};
use tfstl::dynamics::Bicycle;
use tfstl::stl::{EnvTerm, NAME_LEN, SignalSet, SignalTemplate};

/// Name used for the initial set in `[image].channels`.
const INITIAL: &str = "initial";

fn is_ident(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// `f64` → `f32`, rejecting non-finite values and values that overflow `f32`.
fn f32_of(source: &str, key: &str, v: f64) -> Result<f32, TaskError> {
    let f = v as f32;
    if !v.is_finite() || !f.is_finite() {
        return Err(TaskError::key(
            source,
            key,
            format!("{v} is not a finite f32"),
        ));
    }
    Ok(f)
}

fn vec_f32(source: &str, key: &str, v: &[f64], len: usize) -> Result<Vec<f32>, TaskError> {
    if v.len() != len {
        return Err(TaskError::key(
            source,
            key,
            format!("expected {len} numbers, found {}", v.len()),
        ));
    }
    v.iter()
        .enumerate()
        .map(|(i, &x)| f32_of(source, &format!("{key}[{i}]"), x))
        .collect()
}

fn pair(source: &str, key: &str, v: [f64; 2]) -> Result<[f32; 2], TaskError> {
    Ok([
        f32_of(source, &format!("{key}[0]"), v[0])?,
        f32_of(source, &format!("{key}[1]"), v[1])?,
    ])
}

pub(super) fn build(file: TaskFile, source: &str) -> Result<Task, TaskError> {
    let src = source;
    let key = |k: &str, m: String| TaskError::key(src, k, m);

    if file.name.is_empty()
        || !file
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
    {
        return Err(key(
            "name",
            format!(
                "`{}` must be non-empty letters, digits, `_` or `-`",
                file.name
            ),
        ));
    }
    if file.horizon == 0 || file.horizon > TASK_MAX_HORIZON {
        return Err(key(
            "horizon",
            format!("{} outside 1..={TASK_MAX_HORIZON}", file.horizon),
        ));
    }

    // Dynamics.
    let d = &file.dynamics;
    let bicycle = Bicycle {
        l_r: f32_of(src, "dynamics.l_r", d.l_r)?,
        l_f: f32_of(src, "dynamics.l_f", d.l_f)?,
        dt: f32_of(src, "dynamics.dt", d.dt)?,
        v_min: f32_of(src, "dynamics.v_min", d.v_min)?,
        v_max: f32_of(src, "dynamics.v_max", d.v_max)?,
        u_min: pair(src, "dynamics.u_min", d.u_min)?,
        u_max: pair(src, "dynamics.u_max", d.u_max)?,
        disturbance_std: pair(src, "dynamics.disturbance_std", d.disturbance_std)?,
    };
    bicycle
        .check()
        .map_err(|e| key("dynamics", e.to_string()))?;

    // Environment.
    let e = &file.env;
    let np = e.names.len();
    if np > TASK_ENV {
        return Err(key(
            "env.names",
            format!("{np} parameters; at most {TASK_ENV}"),
        ));
    }
    for (i, n) in e.names.iter().enumerate() {
        if !is_ident(n) {
            return Err(key(
                &format!("env.names[{i}]"),
                format!("`{n}` is not an identifier"),
            ));
        }
        if e.names[..i].contains(n) {
            return Err(key(
                &format!("env.names[{i}]"),
                format!("`{n}` is named twice"),
            ));
        }
    }
    let env_lo = vec_f32(src, "env.lo", &e.lo, np)?;
    let env_hi = vec_f32(src, "env.hi", &e.hi, np)?;
    for i in 0..np {
        if env_lo[i] > env_hi[i] {
            return Err(key(
                &format!("env.lo[{i}]"),
                format!("{} is above env.hi[{i}] = {}", env_lo[i], env_hi[i]),
            ));
        }
    }
    let ood = match &e.ood {
        Some(v) => Some(vec_f32(src, "env.ood", v, np)?),
        None => None,
    };

    // Initial set.
    let lo = vec_f32(src, "initial.lo", &file.initial.lo, NX)?;
    let hi = vec_f32(src, "initial.hi", &file.initial.hi, NX)?;
    let x0_lo: [f32; NX] = core::array::from_fn(|i| lo[i]);
    let x0_hi: [f32; NX] = core::array::from_fn(|i| hi[i]);
    for i in 0..NX {
        if x0_lo[i] > x0_hi[i] {
            return Err(key(
                &format!("initial.lo[{i}]"),
                format!("{} is above initial.hi[{i}] = {}", x0_lo[i], x0_hi[i]),
            ));
        }
    }
    if x0_lo[3] < bicycle.v_min || x0_hi[3] > bicycle.v_max {
        return Err(key(
            "initial",
            format!(
                "speed range [{}, {}] leaves the bicycle's [{}, {}]",
                x0_lo[3], x0_hi[3], bicycle.v_min, bicycle.v_max
            ),
        ));
    }

    // World window.
    let w = &file.world;
    for (k, r) in [("world.x", w.x), ("world.y", w.y)] {
        if !r.iter().all(|v| v.is_finite()) || r[0] >= r[1] {
            return Err(key(
                k,
                format!("[{}, {}] must be finite with lo < hi", r[0], r[1]),
            ));
        }
    }
    let (wx, wy) = (w.x[1] - w.x[0], w.y[1] - w.y[0]);
    if (wx - wy).abs() > 1e-9 * wx.max(wy) {
        return Err(key(
            "world",
            format!("the window must be square; it is {wx} x {wy}"),
        ));
    }
    let world = World { x: w.x, y: w.y };

    // Regions.
    let mut regions: Vec<Region> = Vec::new();
    for (i, r) in file.regions.iter().enumerate() {
        let region = region(src, i, r, &e.names)?;
        if region.name == INITIAL || regions.iter().any(|q| q.name == region.name) {
            return Err(key(
                &format!("regions[{i}].name"),
                format!("`{}` is taken", region.name),
            ));
        }
        regions.push(region);
    }
    // Moves are affine, so valid shapes at every corner of the range (and at `ood`) are
    // valid everywhere the task samples.
    let mut probes: Vec<Vec<f32>> = (0..1usize << np)
        .map(|m| {
            (0..np)
                .map(|i| {
                    if m >> i & 1 == 1 {
                        env_hi[i]
                    } else {
                        env_lo[i]
                    }
                })
                .collect()
        })
        .collect();
    probes.extend(ood.clone());
    for (i, r) in regions.iter().enumerate() {
        for p in &probes {
            if !r.place(p).is_valid() {
                return Err(key(
                    &format!("regions[{i}]"),
                    format!(
                        "`{}` has a negative radius or an empty box at environment {p:?}",
                        r.name
                    ),
                ));
            }
        }
    }

    // Image channels.
    if file.image.channels.is_empty() {
        return Err(key("image.channels", "needs at least one channel".into()));
    }
    let mut channels = Vec::new();
    for (i, c) in file.image.channels.iter().enumerate() {
        channels.push(if c == INITIAL {
            Channel::Initial
        } else {
            let idx = regions.iter().position(|r| &r.name == c).ok_or_else(|| {
                key(
                    &format!("image.channels[{i}]"),
                    format!("`{c}` is neither `initial` nor a region"),
                )
            })?;
            Channel::Region(idx)
        });
    }

    // Signals and their template.
    if file.signals.len() > TASK_NS {
        return Err(key(
            "signals",
            format!(
                "{} signals; the runtime capacity is {TASK_NS}",
                file.signals.len()
            ),
        ));
    }
    let mut base = SignalSet::<TASK_NS>::new();
    let mut terms: Vec<EnvTerm> = Vec::new();
    for (i, s) in file.signals.iter().enumerate() {
        let (map, moves) = signal(src, i, s, &regions)?;
        base.push(&s.name, map).map_err(|_| {
            key(
                &format!("signals[{i}].name"),
                format!(
                    "`{}` is empty, longer than {NAME_LEN} bytes or named twice",
                    s.name
                ),
            )
        })?;
        for m in moves {
            terms.push(EnvTerm {
                signal: i as u8,
                field: m.field,
                env: m.param as u8,
                coeff: m.coeff,
            });
        }
    }
    if terms.len() > TASK_NT {
        return Err(key(
            "signals",
            format!(
                "the signals need {} environment terms; the runtime capacity is {TASK_NT}",
                terms.len()
            ),
        ));
    }
    let mut template = SignalTemplate::<TASK_NS, TASK_NT>::fixed(base);
    for t in terms {
        template
            .push_term(t)
            .map_err(|e| key("signals", e.to_string()))?;
    }
    template
        .check(NX, np)
        .map_err(|e| key("signals", e.to_string()))?;
    let signal_names: Vec<String> = file.signals.iter().map(|s| s.name.clone()).collect();

    // Spec.
    let mut names = SignalNames::fixed(signal_names.iter().cloned());
    let formula =
        parse::<TASK_CAP>(&file.spec, &mut names).map_err(|e| key("spec", e.to_string()))?;

    // Driver roles.
    let driver = match &file.driver {
        None => None,
        Some(dr) => {
            let disc = |k: &str, name: &str| -> Result<usize, TaskError> {
                let i = regions.iter().position(|r| r.name == name).ok_or_else(|| {
                    key(&format!("driver.{k}"), format!("`{name}` is not a region"))
                })?;
                if !matches!(regions[i].base, Shape::Disc { .. }) {
                    return Err(key(
                        &format!("driver.{k}"),
                        format!("`{name}` must be a disc"),
                    ));
                }
                Ok(i)
            };
            let speed = |k: &str, v: f64| -> Result<f32, TaskError> {
                let f = f32_of(src, &format!("driver.{k}"), v)?;
                if f <= bicycle.v_min {
                    return Err(key(
                        &format!("driver.{k}"),
                        format!("{f} must be above v_min = {}", bicycle.v_min),
                    ));
                }
                Ok(f)
            };
            if dr.cover_samples == 0 || dr.cover_samples > file.horizon {
                return Err(key(
                    "driver.cover_samples",
                    format!("{} outside 1..=horizon", dr.cover_samples),
                ));
            }
            Some(DriverRoles {
                cover: disc("cover", &dr.cover)?,
                cover_samples: dr.cover_samples as usize,
                cover_speed: speed("cover_speed", dr.cover_speed)?,
                avoid: disc("avoid", &dr.avoid)?,
                goal: disc("goal", &dr.goal)?,
                goal_speed: speed("goal_speed", dr.goal_speed)?,
            })
        }
    };

    Ok(Task {
        file,
        source: source.to_owned(),
        bicycle,
        env_lo,
        env_hi,
        ood,
        x0_lo,
        x0_hi,
        world,
        regions,
        channels,
        template,
        signal_names,
        formula,
        driver,
    })
}

fn region(src: &str, i: usize, r: &RegionFile, env: &[String]) -> Result<Region, TaskError> {
    let k = |f: &str| format!("regions[{i}].{f}");
    let err = |f: &str, m: String| TaskError::key(src, k(f), m);
    if !is_ident(&r.name) {
        return Err(err("name", format!("`{}` is not an identifier", r.name)));
    }
    let base = match r.shape.as_str() {
        "disc" => {
            if r.lo.is_some() || r.hi.is_some() {
                return Err(err(
                    "shape",
                    "a disc has `centre` and `radius`, not `lo`/`hi`".into(),
                ));
            }
            let centre = r
                .centre
                .ok_or_else(|| err("centre", "a disc needs `centre`".into()))?;
            let radius = r
                .radius
                .ok_or_else(|| err("radius", "a disc needs `radius`".into()))?;
            Shape::Disc {
                centre: pair(src, &k("centre"), centre)?,
                radius: f32_of(src, &k("radius"), radius)?,
            }
        }
        "box" => {
            if r.centre.is_some() || r.radius.is_some() {
                return Err(err(
                    "shape",
                    "a box has `lo` and `hi`, not `centre`/`radius`".into(),
                ));
            }
            let lo = r.lo.ok_or_else(|| err("lo", "a box needs `lo`".into()))?;
            let hi = r.hi.ok_or_else(|| err("hi", "a box needs `hi`".into()))?;
            Shape::Box {
                lo: pair(src, &k("lo"), lo)?,
                hi: pair(src, &k("hi"), hi)?,
            }
        }
        other => {
            return Err(err(
                "shape",
                format!("`{other}` is not a shape (use \"disc\" or \"box\")"),
            ));
        }
    };
    let mut moves = Vec::new();
    for (j, m) in r.moves.iter().enumerate() {
        let mk = format!("moves[{j}]");
        let field = parse_field(&m.field)
            .filter(|f| base.has_field(*f))
            .ok_or_else(|| {
                err(
                    &format!("{mk}.field"),
                    format!("`{}` is not a field of a {}", m.field, r.shape),
                )
            })?;
        let param = env.iter().position(|n| *n == m.param).ok_or_else(|| {
            err(
                &format!("{mk}.param"),
                format!("`{}` is not an environment parameter", m.param),
            )
        })?;
        let coeff = f32_of(src, &k(&format!("{mk}.coeff")), m.coeff)?;
        moves.push(Move {
            field,
            param,
            coeff,
        });
    }
    Ok(Region {
        name: r.name.clone(),
        base,
        moves,
    })
}

fn signal(
    src: &str,
    i: usize,
    s: &SignalFile,
    regions: &[Region],
) -> Result<(tfstl::stl::SignalMap, Vec<Move>), TaskError> {
    let err = |f: &str, m: String| TaskError::key(src, format!("signals[{i}].{f}"), m);
    let comp = |f: &str, c: u8| -> Result<u8, TaskError> {
        if (c as usize) < NX {
            Ok(c)
        } else {
            Err(err(f, format!("state component {c} outside 0..{NX}")))
        }
    };
    match (&s.distance_to, s.component) {
        (Some(name), None) => {
            let r = regions
                .iter()
                .find(|r| &r.name == name)
                .ok_or_else(|| err("distance_to", format!("`{name}` is not a region")))?;
            let xy =
                s.xy.ok_or_else(|| err("xy", "a distance needs `xy = [x index, y index]`".into()))?;
            let (x, y) = (comp("xy", xy[0])?, comp("xy", xy[1])?);
            Ok((r.base.signal_map(x, y), r.moves.clone()))
        }
        (None, Some(c)) => {
            if s.xy.is_some() {
                return Err(err("xy", "only a `distance_to` signal takes `xy`".into()));
            }
            Ok((
                tfstl::stl::SignalMap::Component {
                    index: comp("component", c)?,
                },
                Vec::new(),
            ))
        }
        _ => Err(err(
            "name",
            format!(
                "`{}` needs exactly one of `distance_to` and `component`",
                s.name
            ),
        )),
    }
}
