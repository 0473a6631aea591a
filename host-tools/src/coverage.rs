//! The paper's coverage task as a [`ModelConfig`], built in code.
//!
//! Stand-in until the task module (`tfstl_tools::task`, tasks as TOML files) lands: the spec
//! `((F G[0,8] cov) U (F G goal)) & G !obs` with `cov = d_cov < 0 & V < 2`,
//! `goal = d_goal < 0 & V < 0.5`, `obs = d_obs < 0`; the coverage disc at `(x_cov, 3.5)`, r 2,
//! the obstacle at `((x_cov + 5) / 2, 9)`, r 1.5, the goal at `(5, 13)`, r 1 (DESIGN §6), with
//! `x_cov` as environment parameter 0. Horizon 55, [`Bicycle::PAPER`].

use tfstl::adapt::AdaptConfig;
use tfstl::dynamics::Bicycle;
use tfstl::model::ModelConfig;
use tfstl::policy::Standardise;
use tfstl::stl::{
    Cmp, EnvTerm, Formula, FormulaError, Interval, MapField, SignalError, SignalMap, SignalSet,
    SignalTemplate,
};

/// Formula capacity (the coverage spec has 15 nodes).
pub const CAP: usize = 16;
/// Signals: `d_cov`, `V`, `d_goal`, `d_obs`.
pub const NS: usize = 4;
/// Environment terms of the signal template (coverage and obstacle centres move with `x_cov`).
pub const NT: usize = 2;
/// Control steps per episode.
pub const HORIZON: u16 = 55;
/// Range of `x_cov` in training; 11 is the out-of-distribution test.
pub const X_COV: (f32, f32) = (1.0, 10.0);
/// Initial set `[x, y, ψ, V]`: lower corner.
pub const X0_LO: [f32; 4] = [2.0, -4.0, core::f32::consts::FRAC_PI_4, 0.0];
/// Initial set `[x, y, ψ, V]`: upper corner.
pub const X0_HI: [f32; 4] = [8.0, -2.0, 3.0 * core::f32::consts::FRAC_PI_4, 2.0];

/// LSTM input standardisation: roughly the workspace's centre and spread (x ∈ [2, 8] and the
/// coverage discs span x ∈ [−1, 12]; y runs from −4 to the goal at 13; heading about π/2; V in
/// [0, 5] with most time below 3). Replaced by the demonstrations' statistics when trained.
pub const INPUT: Standardise<4> = Standardise {
    mean: [5.0, 4.5, core::f32::consts::FRAC_PI_2, 1.5],
    std: [3.0, 6.0, 0.8, 1.5],
};

/// Control statistics for imitation: zero mean, the standard deviation of a uniform over the
/// control box (`a ∈ [−3, 3]`: √3; `δ ∈ [−0.344, 0.344]`: 0.344/√3).
pub const CONTROLS: Standardise<2> = Standardise {
    mean: [0.0, 0.0],
    std: [1.732_050_8, 0.198_608_3],
};

/// The coverage model configuration. Adaptation defaults: `M = 4` disturbance samples,
/// `N_gd = 3`, Adam at lr 1e-3, exact semantics ([`AdaptConfig::default`]); TF*-n overrides
/// `N_gd` per controller and firmware may lower `M`.
pub fn config() -> Result<ModelConfig<CAP, NS, NT>, CoverageError> {
    Ok(ModelConfig {
        dynamics: Bicycle::PAPER,
        input: INPUT,
        controls: CONTROLS,
        horizon: HORIZON,
        env_dim: 1,
        formula: formula()?,
        signals: signals()?,
        adapt: AdaptConfig::default(),
    })
}

/// Why the built-in configuration could not be built (a capacity too small: a bug).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CoverageError {
    /// The formula.
    Formula(FormulaError),
    /// The signals.
    Signals(SignalError),
}

impl core::fmt::Display for CoverageError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CoverageError::Formula(e) => write!(f, "coverage spec: {e}"),
            CoverageError::Signals(e) => write!(f, "coverage signals: {e}"),
        }
    }
}

impl std::error::Error for CoverageError {}

impl From<FormulaError> for CoverageError {
    fn from(e: FormulaError) -> Self {
        CoverageError::Formula(e)
    }
}

impl From<SignalError> for CoverageError {
    fn from(e: SignalError) -> Self {
        CoverageError::Signals(e)
    }
}

fn disc(cx: f32, cy: f32, r: f32) -> SignalMap {
    SignalMap::Circle {
        x: 0,
        y: 1,
        centre: [cx, cy],
        radius: r,
    }
}

/// The signal template: `d_cov` (centre x = x_cov), `V`, `d_goal`, `d_obs` (centre
/// x = 2.5 + x_cov / 2).
pub fn signals() -> Result<SignalTemplate<NS, NT>, CoverageError> {
    let mut s = SignalSet::new();
    s.push("d_cov", disc(0.0, 3.5, 2.0))?;
    s.push("V", SignalMap::Component { index: 3 })?;
    s.push("d_goal", disc(5.0, 13.0, 1.0))?;
    s.push("d_obs", disc(2.5, 9.0, 1.5))?;
    let mut t = SignalTemplate::fixed(s);
    t.push_term(EnvTerm {
        signal: 0,
        field: MapField::CentreX,
        env: 0,
        coeff: 1.0,
    })?;
    t.push_term(EnvTerm {
        signal: 3,
        field: MapField::CentreX,
        env: 0,
        coeff: 0.5,
    })?;
    Ok(t)
}

/// `((F G[0,8] (d_cov < 0 & V < 2)) U (F G (d_goal < 0 & V < 0.5))) & G !(d_obs < 0)` over the
/// signals of [`signals`].
pub fn formula() -> Result<Formula<CAP>, CoverageError> {
    let mut f = Formula::new();
    let a = f.pred(0, Cmp::Lt, 0.0)?;
    let b = f.pred(1, Cmp::Lt, 2.0)?;
    let cov = f.and(a, b)?;
    let g = f.always(Interval::bounded(0, 8)?, cov)?;
    let lhs = f.eventually(Interval::ALL, g)?;
    let c = f.pred(2, Cmp::Lt, 0.0)?;
    let d = f.pred(1, Cmp::Lt, 0.5)?;
    let goal = f.and(c, d)?;
    let gg = f.always(Interval::ALL, goal)?;
    let rhs = f.eventually(Interval::ALL, gg)?;
    let u = f.until(Interval::ALL, lhs, rhs)?;
    let o = f.pred(3, Cmp::Lt, 0.0)?;
    let no = f.not(o)?;
    let safe = f.always(Interval::ALL, no)?;
    f.and(u, safe)?;
    Ok(f)
}
