//! A scripted driver that handles the bicycle the way a person with a joystick would.
//!
//! The driver looks at the car every sample and decides where to point the stick:
//!
//! * **where to go** — pure pursuit of a look-ahead point on a route planned at the start:
//!   into the cover disc along a line between the way the person arrives and the way they will
//!   leave, through an aim point near its centre, then round the avoid disc on its *natural*
//!   side ([`Scene::natural_side`]: the shorter way from the cover disc's centre to the goal's,
//!   decided per environment) with a personal clearance and no turn tighter than the car can
//!   make, to a stop point near the goal's centre. When holding the steering would run the car
//!   into the avoid disc within the next couple of seconds, the person steers away (the nearest
//!   steering that clears);
//! * **how fast** — a preferred cruising speed, braking early (comfortable deceleration, with
//!   anticipation) so as to be slow when entering the cover disc; creeping through it, slower
//!   still when the far edge comes close, until it has been inside for a few samples more than
//!   the spec needs; then on to the goal, braking towards the stop point, braking hard once
//!   well inside the goal (or past the stop point) and holding the brake;
//! * **the stick** — the commanded `(a, δ)` reaches the car through a first-order lag (the
//!   person's reaction) and rate limits (how fast a thumb moves), with a little slowly varying
//!   tremor, so controls are smooth and never bang-bang; the first samples may pass before the
//!   person reacts at all.
//!
//! Everything personal — speeds, braking, look-ahead, lag, rate limits, tremor, clearance,
//! aim and stop offsets, the line through the cover disc, how many extra samples to linger —
//! is drawn per trial ([`Style::sample`]). Nothing here guarantees success: the caller
//! ([`super::generate`]) keeps a run only if it satisfies the spec and passed the avoid disc
//! on the natural side ([`Scene::passed_side`]).
//!
//! Two versions of the route into the cover disc exist ([`DriverVersion`]): `v1` enters along
//! the line it will leave by, `v2` (the default) along a blend of the arrival and exit lines,
//! which fewer initial states botch. The shipped `weights/demos/coverage` was made by `v1`;
//! each version's runs are reproducible from their seed, byte for byte.

use super::path::{Path, Side, around, around_turning, dist, length, wrap};
use crate::task::{DriverRoles, Env, NU, NX, Shape, Task};
use tfstl::dynamics::Dynamics;
use tfstl::rng::Rng;

/// Which version of the scripted driver drives (recorded in `index.json` by its name).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DriverVersion {
    /// Enters the cover disc along the line it will leave by; a speed margin of 0.5 m/s below
    /// the cover speed. Made the shipped `weights/demos/coverage`.
    V1,
    /// Enters along a blend of the arrival and exit lines ([`Style::chord_blend`]) and runs on
    /// past the aim point ([`Style::chord_ahead`]); the speed margin scales with the limit.
    #[default]
    V2,
}

impl DriverVersion {
    /// The name written into `index.json`.
    pub fn name(self) -> &'static str {
        match self {
            DriverVersion::V1 => "tfstl scripted driver v1",
            DriverVersion::V2 => "tfstl scripted driver v2",
        }
    }
}

/// One person's way of driving one trial.
#[derive(Clone, Debug, PartialEq)]
pub struct Style {
    /// The driver version these draws are for.
    pub version: DriverVersion,
    /// Preferred speed towards the cover disc (m/s).
    pub v_cruise_in: f64,
    /// Preferred speed towards the goal (m/s).
    pub v_cruise_out: f64,
    /// Preferred speed inside the cover disc (m/s).
    pub v_cover: f64,
    /// Deceleration planned for when braking (m/s²).
    pub decel: f64,
    /// Speed-error gain of the accelerator (1/s).
    pub k_speed: f64,
    /// Largest acceleration the person asks for (m/s²).
    pub acc_max: f64,
    /// Hardest braking the person asks for (m/s², positive).
    pub brake_max: f64,
    /// Brake held once stopped (m/s², positive).
    pub hold: f64,
    /// Look-ahead at standstill (m) and per m/s.
    pub look: f64,
    /// Look-ahead growth with speed (s).
    pub look_per_speed: f64,
    /// Stick lag time constants `[a, δ]` (s).
    pub tau: [f64; 2],
    /// Stick rate limits `[a (m/s³), δ (rad/s)]`.
    pub rate: [f64; 2],
    /// Tremor standard deviations `[a, δ]`.
    pub tremor: [f64; 2],
    /// How deep inside the cover disc counts as "in" (m).
    pub cover_margin: f64,
    /// Extra samples to stay in the cover disc beyond what the spec needs.
    pub cover_extra: usize,
    /// Aim point offset from the cover disc's centre (m).
    pub aim: [f64; 2],
    /// Clearance the route keeps from the avoid disc (m).
    pub clearance: f64,
    /// The tightest turn the route plans, as a multiple of the car's tightest.
    pub turn_scale: f64,
    /// Clearance below which the person steers away from the avoid disc (m).
    pub keep_off: f64,
    /// How far before the aim point the route enters along the line it leaves by (m).
    pub entry: f64,
    /// Direction of the line through the cover disc: 0 = the way the person arrives, 1 = the
    /// way they leave towards the avoid disc (`v2`; `v1` draws none and enters along 1).
    pub chord_blend: f64,
    /// How far past the aim point the line through the cover disc runs (m; `v2`, `v1` draws
    /// none).
    pub chord_ahead: f64,
    /// How deep inside the goal the person starts braking to a stop (m).
    pub goal_margin: f64,
    /// Stop point offset from the goal's centre (m).
    pub stop: [f64; 2],
    /// Samples before the person first touches the stick.
    pub delay: usize,
}

/// A Gaussian offset with standard deviation `std`, clipped to length `max`.
fn offset(rng: &mut Rng, std: f64, max: f64) -> [f64; 2] {
    let v = [std * rng.gaussian() as f64, std * rng.gaussian() as f64];
    let n = libm::hypot(v[0], v[1]);
    if n > max {
        [v[0] * max / n, v[1] * max / n]
    } else {
        v
    }
}

impl Style {
    /// Draws a trial's style for driver `version` (a fixed number of draws, in a fixed order;
    /// `v1` draws no chord).
    pub fn sample(rng: &mut Rng, version: DriverVersion) -> Style {
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.uniform() as f64;
        let v_cruise_in = u(1.5, 2.6);
        let v_cruise_out = u(1.4, 2.5);
        let v_cover = u(0.45, 0.95);
        let decel = u(0.55, 0.95);
        let k_speed = u(0.8, 1.4);
        let acc_max = u(0.8, 1.5);
        let brake_max = u(1.3, 2.2);
        let hold = u(0.5, 1.2);
        let look = u(1.4, 2.2);
        let look_per_speed = u(0.3, 0.6);
        let tau = [u(0.2, 0.55), u(0.15, 0.45)];
        let rate = [u(2.0, 4.0), u(0.45, 0.8)];
        let tremor = [u(0.02, 0.07), u(0.003, 0.012)];
        let cover_margin = u(0.3, 0.5);
        let cover_extra = 1 + (u(0.0, 3.0) as usize).min(2);
        let clearance = u(0.7, 1.2);
        let keep_off = u(0.35, 0.55);
        let turn_scale = u(1.02, 1.2);
        let entry = u(0.8, 1.5);
        let goal_margin = u(0.3, 0.45);
        let (chord_blend, chord_ahead) = match version {
            DriverVersion::V1 => (1.0, 0.0),
            DriverVersion::V2 => (u(0.3, 1.0), u(0.3, 1.2)),
        };
        let delay = (u(0.0, 3.0) as usize).min(2);
        let aim = offset(rng, 0.3, 0.6);
        let stop = offset(rng, 0.15, 0.3);
        Style {
            version,
            v_cruise_in,
            v_cruise_out,
            v_cover,
            decel,
            k_speed,
            acc_max,
            brake_max,
            hold,
            look,
            look_per_speed,
            tau,
            rate,
            tremor,
            cover_margin,
            cover_extra,
            aim,
            clearance,
            turn_scale,
            keep_off,
            entry,
            goal_margin,
            chord_blend,
            chord_ahead,
            stop,
            delay,
        }
    }
}

/// States `x_0 ..= x_T` and the applied controls `u_0 .. u_{T−1}` (`x_{t+1} = step(x_t, u_t)`).
#[derive(Clone, Debug, PartialEq)]
pub struct Run {
    /// States.
    pub states: Vec<[f32; NX]>,
    /// Applied controls.
    pub controls: Vec<[f32; NU]>,
}

/// Why the driver cannot drive a task.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct DriverError(pub String);

fn disc(shape: Shape) -> Option<([f64; 2], f64)> {
    match shape {
        Shape::Disc { centre, radius } => {
            Some(([centre[0] as f64, centre[1] as f64], radius as f64))
        }
        Shape::Box { .. } => None,
    }
}

/// The discs the driver works with in one environment.
#[derive(Clone, Copy, Debug)]
pub struct Scene {
    /// Cover disc.
    pub cover: ([f64; 2], f64),
    /// Avoid disc.
    pub avoid: ([f64; 2], f64),
    /// Goal disc.
    pub goal: ([f64; 2], f64),
}

impl Scene {
    /// The three role discs of `roles` placed in `env`.
    pub fn new(task: &Task, roles: &DriverRoles, env: &Env) -> Result<Scene, DriverError> {
        let get = |i: usize| {
            task.region(env, i)
                .and_then(disc)
                .ok_or_else(|| DriverError(format!("driver region {i} is not a disc")))
        };
        Ok(Scene {
            cover: get(roles.cover)?,
            avoid: get(roles.avoid)?,
            goal: get(roles.goal)?,
        })
    }

    /// The natural side round the avoid disc: the shorter way from the cover disc's centre to
    /// the goal's, at the avoid disc's own radius (ties go counter-clockwise).
    pub fn natural_side(&self) -> Side {
        let (a, g, (o, r)) = (self.cover.0, self.goal.0, self.avoid);
        let ccw = length(&around(a, g, o, r, Side::Ccw));
        let cw = length(&around(a, g, o, r, Side::Cw));
        if cw < ccw { Side::Cw } else { Side::Ccw }
    }
}

impl Scene {
    /// The side a trajectory passed the avoid disc on: at the sample nearest the disc, whether
    /// the disc lay left (`Ccw`) or right (`Cw`) of the direction of travel. `None` for a
    /// trajectory that never moves near it.
    pub fn passed_side(&self, states: &[[f32; NX]]) -> Option<Side> {
        let o = self.avoid.0;
        let pos = |x: &[f32; NX]| [x[0] as f64, x[1] as f64];
        let (k, _) = states
            .iter()
            .enumerate()
            .map(|(k, x)| (k, dist(pos(x), o)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        let (a, b) = match (states.get(k.wrapping_sub(1)), states.get(k + 1)) {
            (_, Some(n)) if dist(pos(n), pos(&states[k])) > 1e-6 => (pos(&states[k]), pos(n)),
            (Some(p), _) => (pos(p), pos(&states[k])),
            _ => return None,
        };
        let v = [b[0] - a[0], b[1] - a[1]];
        let w = [o[0] - a[0], o[1] - a[1]];
        let cross = v[0] * w[1] - v[1] * w[0];
        if cross > 0.0 {
            Some(Side::Ccw)
        } else if cross < 0.0 {
            Some(Side::Cw)
        } else {
            None
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Approach,
    Cover,
    ToGoal,
    Stop,
}

/// Slowly varying stick tremor: AR(1) with correlation 0.7 per sample.
struct Tremor {
    state: [f64; NU],
}

impl Tremor {
    fn next(&mut self, rng: &mut Rng, std: [f64; NU]) -> [f64; NU] {
        const RHO: f64 = 0.7;
        let k = (1.0 - RHO * RHO).sqrt();
        for i in 0..NU {
            self.state[i] = RHO * self.state[i] + k * std[i] * rng.gaussian() as f64;
        }
        self.state
    }
}

/// Drives one trial from `x0` in `env` with `style`; `rng` supplies the tremor.
pub fn drive(
    task: &Task,
    roles: &DriverRoles,
    env: &Env,
    x0: [f32; NX],
    style: &Style,
    rng: &mut Rng,
) -> Result<Run, DriverError> {
    let bike = task.dynamics();
    let scene = Scene::new(task, roles, env)?;
    let side = scene.natural_side();
    let dt = bike.dt as f64;
    let (lo, hi) = bike.control_bounds();
    let car = Car {
        l_r: bike.l_r as f64,
        l_f: bike.l_f as f64,
    };
    let (c_cov, r_cov) = scene.cover;
    let (c_obs, r_obs) = scene.avoid;
    let (c_goal, r_goal) = scene.goal;
    let aim = [c_cov[0] + style.aim[0], c_cov[1] + style.aim[1]];
    let stop = [c_goal[0] + style.stop[0], c_goal[1] + style.stop[1]];
    // Below the spec's speed limit with a margin (0.5 m/s for coverage's 2 m/s).
    let (cover_speed, v_cover) = match style.version {
        DriverVersion::V1 => (roles.cover_speed as f64 - 0.5, style.v_cover),
        DriverVersion::V2 => {
            let limit =
                roles.cover_speed as f64 * 0.75_f64.max(1.0 - 0.5 / roles.cover_speed as f64);
            (limit, style.v_cover.min(limit))
        }
    };
    let dwell = roles.cover_samples + style.cover_extra;
    let alpha = style.tau.map(|t| 1.0 - libm::exp(-dt / t));

    let turn_r = car.min_turn_radius(hi[1] as f64) * style.turn_scale;
    let route_start = [x0[0] as f64, x0[1] as f64];
    let (route, entry) = match style.version {
        DriverVersion::V1 => {
            // Into the cover disc along the line it will leave by, then round the avoid disc
            // to the stop point.
            let onward = around_turning(aim, stop, c_obs, r_obs + style.clearance, turn_r, side);
            let exit = onward.get(1).copied().unwrap_or(stop);
            let d_exit = dist(exit, aim).max(1e-9);
            let back = style.entry.min(r_cov - style.cover_margin);
            let entry = [
                aim[0] - back * (exit[0] - aim[0]) / d_exit,
                aim[1] - back * (exit[1] - aim[1]) / d_exit,
            ];
            let mut route = vec![route_start, entry];
            route.extend(onward);
            (route, entry)
        }
        DriverVersion::V2 => {
            // Through the cover disc along a line between the way the person arrives and the
            // way they will leave, then round the avoid disc to the stop point.
            let unit = |a: [f64; 2], b: [f64; 2]| {
                let l = dist(a, b).max(1e-9);
                [(b[0] - a[0]) / l, (b[1] - a[1]) / l]
            };
            let leave = around_turning(aim, stop, c_obs, r_obs + style.clearance, turn_r, side);
            let u_out = unit(aim, leave.get(1).copied().unwrap_or(stop));
            let u_in = unit(route_start, aim);
            let w = style.chord_blend;
            let chord = unit(
                [0.0, 0.0],
                [
                    w * u_out[0] + (1.0 - w) * u_in[0],
                    w * u_out[1] + (1.0 - w) * u_in[1],
                ],
            );
            let inner = r_cov - style.cover_margin;
            let back = style.entry.min(inner);
            let entry = [aim[0] - back * chord[0], aim[1] - back * chord[1]];
            let ahead = style.chord_ahead.min(inner);
            let out = [aim[0] + ahead * chord[0], aim[1] + ahead * chord[1]];
            let onward = around_turning(out, stop, c_obs, r_obs + style.clearance, turn_r, side);
            let mut route = vec![route_start, entry, aim];
            route.extend(onward);
            (route, entry)
        }
    };
    let path = Path::new(route);
    // Where the route leaves the inner part of the cover disc the person still counts as in.
    let stay = (style.cover_margin - 0.2).max(0.15);
    let s_aim = dist(route_start, entry) + dist(entry, aim);
    let mut s_exit = s_aim;
    while s_exit < path.total() && dist(path.at(s_exit), c_cov) <= r_cov - stay {
        s_exit += 0.05;
    }

    let mut progress = 0.0;
    let mut phase = Phase::Approach;
    let mut inside = 0usize;
    let mut stick = [0.0f64; NU];
    let mut tremor = Tremor { state: [0.0; NU] };
    let n = task.horizon();
    let mut states = Vec::with_capacity(n + 1);
    let mut controls = Vec::with_capacity(n);
    let mut x = x0;
    states.push(x);
    for t in 0..n {
        let p = [x[0] as f64, x[1] as f64];
        let (psi, v) = (x[2] as f64, x[3] as f64);
        let bearing_to = |q: [f64; 2]| wrap(libm::atan2(q[1] - p[1], q[0] - p[0]) - psi);

        // Phase changes, from what the person sees now.
        match phase {
            Phase::Approach | Phase::Cover => {
                let depth = r_cov - dist(p, c_cov);
                let need = if phase == Phase::Cover {
                    stay
                } else {
                    style.cover_margin
                };
                if depth >= need && v <= cover_speed {
                    inside += 1;
                    phase = Phase::Cover;
                } else if inside >= roles.cover_samples {
                    // Out a little early, but long enough: carry on.
                    inside = dwell;
                } else {
                    inside = 0;
                    phase = Phase::Approach;
                }
                if inside >= dwell {
                    phase = Phase::ToGoal;
                }
            }
            Phase::ToGoal => {
                let d = dist(p, stop);
                let depth = r_goal - dist(p, c_goal);
                let passed = d < 1.5 && bearing_to(stop).abs() > 1.75;
                if d < 0.25 || depth >= style.goal_margin || passed {
                    phase = Phase::Stop;
                }
            }
            Phase::Stop => {}
        }

        // Steering: pure pursuit of a look-ahead point on the route, overridden (to the
        // nearest steering that clears) when the path it would give runs into the avoid disc.
        progress = path.project(p, progress, progress + 4.0).max(progress);
        let look = style.look + style.look_per_speed * v;
        let target = path.at(progress + look);
        let d_target = dist(p, target).max(0.3);
        let kappa = 2.0 * libm::sin(bearing_to(target)) / d_target;
        let mut delta_cmd = car.steer_for(kappa).clamp(lo[1] as f64, hi[1] as f64);
        if phase != Phase::Stop {
            let reach = (2.0 * v + 1.5).max(2.5);
            let keep = r_obs + style.keep_off;
            delta_cmd = car.clear_steer(
                p,
                psi,
                delta_cmd,
                reach,
                (c_obs, keep),
                (lo[1] as f64, hi[1] as f64),
            );
        }

        // Speed.
        let anticipate = v * (style.tau[0] + dt);
        let v_ref = match phase {
            Phase::Approach => {
                let d_in = (dist(p, c_cov) - (r_cov - style.cover_margin) - anticipate).max(0.0);
                style
                    .v_cruise_in
                    .min((v_cover * v_cover + 2.0 * style.decel * d_in).sqrt())
            }
            Phase::Cover => {
                let left = (dwell - inside) as f64;
                let ahead = chord_ahead(p, psi, c_cov, r_cov - stay);
                let room = ((s_exit - progress).min(ahead + 0.2) - anticipate).max(0.0);
                v_cover.min(room / ((left + 1.0) * dt))
            }
            Phase::ToGoal => {
                let near = dist(p, stop);
                let remaining = if near < 3.0 {
                    near
                } else {
                    (path.total() - progress).max(near)
                };
                let d = (remaining - 0.15 - anticipate).max(0.0);
                style.v_cruise_out.min((2.0 * style.decel * d).sqrt())
            }
            Phase::Stop => 0.0,
        };
        let (a_cmd, delta_cmd) = match phase {
            Phase::Stop if v > 0.05 => (-style.brake_max, 0.0),
            Phase::Stop => (-style.hold, 0.0),
            _ => (
                (style.k_speed * (v_ref - v)).clamp(-style.brake_max, style.acc_max),
                delta_cmd,
            ),
        };

        // The stick: lag, rate limit, tremor; untouched before the person reacts.
        let wobble = tremor.next(rng, style.tremor);
        let want = if t < style.delay {
            [0.0, 0.0]
        } else {
            [a_cmd + wobble[0], delta_cmd + wobble[1]]
        };
        for i in 0..NU {
            let max_step = style.rate[i] * dt;
            stick[i] += (alpha[i] * (want[i] - stick[i])).clamp(-max_step, max_step);
        }
        if phase == Phase::Stop {
            stick[0] = stick[0].min(-0.1);
        }
        let u = bike.actuate(&[stick[0] as f32, stick[1] as f32], &[0.0; NU]);
        stick = [u[0] as f64, u[1] as f64];
        controls.push(u);
        x = bike.step(&x, &u);
        states.push(x);
    }
    Ok(Run { states, controls })
}

/// The driver's picture of the car's geometry (it does not need the exact model).
struct Car {
    l_r: f64,
    l_f: f64,
}

impl Car {
    /// Radius of the tightest turn at steering `delta_max`: `l_r / sin β`.
    fn min_turn_radius(&self, delta_max: f64) -> f64 {
        let beta = libm::atan(self.l_r / (self.l_r + self.l_f) * libm::tan(delta_max));
        self.l_r / libm::sin(beta).max(1e-6)
    }

    /// Steering that gives path curvature `kappa` (`κ = sin β / l_r`).
    fn steer_for(&self, kappa: f64) -> f64 {
        let sb = (kappa * self.l_r).clamp(-0.999, 0.999);
        libm::atan((self.l_r + self.l_f) / self.l_r * libm::tan(libm::asin(sb)))
    }

    /// Smallest distance from the disc centre `o` to the path of length `reach` driven from
    /// `(p, psi)` holding steering `delta`.
    fn clearance(&self, p: [f64; 2], psi: f64, delta: f64, reach: f64, o: [f64; 2]) -> f64 {
        let beta = libm::atan(self.l_r / (self.l_r + self.l_f) * libm::tan(delta));
        let kappa = libm::sin(beta) / self.l_r;
        const STEPS: usize = 16;
        let ds = reach / STEPS as f64;
        let mut q = p;
        let mut best = dist(q, o);
        for k in 0..STEPS {
            let th = psi + beta + kappa * ds * (k as f64 + 0.5);
            q = [q[0] + ds * libm::cos(th), q[1] + ds * libm::sin(th)];
            best = best.min(dist(q, o));
        }
        best
    }

    /// `delta` if holding it keeps `reach` metres of path at least `keep` from the disc
    /// centre; otherwise the nearest steering (0.02 rad steps) that does, or the one that
    /// keeps farthest.
    fn clear_steer(
        &self,
        p: [f64; 2],
        psi: f64,
        delta: f64,
        reach: f64,
        (o, keep): ([f64; 2], f64),
        (lo, hi): (f64, f64),
    ) -> f64 {
        if self.clearance(p, psi, delta, reach, o) >= keep {
            return delta;
        }
        let mut best = (f64::NEG_INFINITY, delta);
        for j in 1..=40 {
            for sgn in [1.0, -1.0] {
                let d = (delta + sgn * 0.02 * j as f64).clamp(lo, hi);
                let c = self.clearance(p, psi, d, reach, o);
                if c >= keep {
                    return d;
                }
                if c > best.0 {
                    best = (c, d);
                }
            }
        }
        best.1
    }
}

/// Distance from `p` along heading `psi` to the circle `(c, r)` (0 when `p` is outside it).
fn chord_ahead(p: [f64; 2], psi: f64, c: [f64; 2], r: f64) -> f64 {
    let d = [libm::cos(psi), libm::sin(psi)];
    let q = [p[0] - c[0], p[1] - c[1]];
    let b = q[0] * d[0] + q[1] * d[1];
    let cc = q[0] * q[0] + q[1] * q[1] - r * r;
    if cc >= 0.0 {
        return 0.0;
    }
    -b + (b * b - cc).sqrt()
}
