//! Why online adaptation misses feasible episodes, and what rescues them: failures of every
//! strategy classified by a strong offline solver ([`solve`], [`classify`]), the adaptation
//! traced along an episode ([`episode`]) and a variant of it ([`variant`]).

pub mod classify;
pub mod episode;
pub mod solve;
pub mod variant;
