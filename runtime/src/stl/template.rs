//! Signal maps whose parameters move with the environment.
//!
//! A task's regions usually depend on the environment (the coverage disc of the paper's case
//! study sits at `(x_cov, 3.5)`). A [`SignalTemplate`] stores the maps for a zero environment
//! plus affine terms `field += coeff · env[i]`; [`SignalTemplate::instantiate`] produces the
//! concrete [`SignalSet`] for one environment parameter vector.

use super::signals::{SignalError, SignalMap, SignalSet, signal_set_bytes};
use crate::footprint::{Abi, heapless_vec, record};
use serde::{Deserialize, Serialize};

/// A numeric parameter of a [`SignalMap`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MapField {
    /// First coordinate of a disc centre.
    CentreX,
    /// Second coordinate of a disc centre.
    CentreY,
    /// Disc radius.
    Radius,
    /// First coordinate of a box's lower corner.
    LoX,
    /// Second coordinate of a box's lower corner.
    LoY,
    /// First coordinate of a box's upper corner.
    HiX,
    /// Second coordinate of a box's upper corner.
    HiY,
    /// Offset of an affine map.
    Bias,
}

/// `signal.field += coeff · env[env]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvTerm {
    /// Which signal of the template.
    pub signal: u8,
    /// Which parameter of its map.
    pub field: MapField,
    /// Which environment parameter.
    pub env: u8,
    /// Coefficient.
    pub coeff: f32,
}

/// Signal maps for environment `0` plus affine dependences on the environment vector.
#[derive(Clone, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct SignalTemplate<const NS: usize, const NT: usize> {
    /// The maps at the zero environment (names included).
    pub base: SignalSet<NS>,
    /// How the environment moves them.
    pub terms: heapless::Vec<EnvTerm, NT>,
}

/// `size_of::<SignalTemplate<ns, nt>>()`.
pub const fn signal_template_bytes(abi: Abi, ns: usize, nt: usize) -> usize {
    let terms = heapless_vec(abi, size_of::<EnvTerm>(), align_of::<EnvTerm>(), nt);
    record(&[signal_set_bytes(abi, ns), terms], abi.usize_bytes)
}

impl<const NS: usize, const NT: usize> SignalTemplate<NS, NT> {
    /// A template without environment terms.
    pub const fn fixed(base: SignalSet<NS>) -> Self {
        SignalTemplate {
            base,
            terms: heapless::Vec::new(),
        }
    }

    /// Adds a term.
    pub fn push_term(&mut self, term: EnvTerm) -> Result<(), SignalError> {
        self.terms
            .push(term)
            .map_err(|_| SignalError::CapacityExceeded)
    }

    /// Checks the template against a state dimension `nx` and an environment dimension `np`:
    /// every term names an existing signal, a field its map has, and an existing parameter.
    pub fn check(&self, nx: usize, np: usize) -> Result<(), SignalError> {
        self.base.check(nx)?;
        for t in &self.terms {
            let map = self
                .base
                .map(t.signal as usize)
                .ok_or(SignalError::ComponentOutOfRange)?;
            if (t.env as usize) >= np {
                return Err(SignalError::ComponentOutOfRange);
            }
            if !t.coeff.is_finite() || field_of(&mut map.clone(), t.field).is_none() {
                return Err(SignalError::BadParameter);
            }
        }
        Ok(())
    }

    /// The signal set for environment `env`, written into `out` (which is replaced).
    pub fn instantiate(
        &self,
        env: &[f32],
        nx: usize,
        out: &mut SignalSet<NS>,
    ) -> Result<(), SignalError> {
        if env.iter().any(|v| !v.is_finite()) {
            return Err(SignalError::BadParameter);
        }
        let mut set = SignalSet::new();
        for i in 0..self.base.len() {
            let (Some(name), Some(map)) = (self.base.name(i), self.base.map(i)) else {
                return Err(SignalError::LengthMismatch);
            };
            let mut map = *map;
            for t in self.terms.iter().filter(|t| t.signal as usize == i) {
                let v = env
                    .get(t.env as usize)
                    .ok_or(SignalError::ComponentOutOfRange)?;
                let f = field_of(&mut map, t.field).ok_or(SignalError::BadParameter)?;
                *f += t.coeff * v;
            }
            set.push(name, map)?;
        }
        set.check(nx)?;
        *out = set;
        Ok(())
    }
}

fn field_of(map: &mut SignalMap, field: MapField) -> Option<&mut f32> {
    match (map, field) {
        (SignalMap::Circle { centre, .. }, MapField::CentreX) => Some(&mut centre[0]),
        (SignalMap::Circle { centre, .. }, MapField::CentreY) => Some(&mut centre[1]),
        (SignalMap::Circle { radius, .. }, MapField::Radius) => Some(radius),
        (SignalMap::Box { lo, .. }, MapField::LoX) => Some(&mut lo[0]),
        (SignalMap::Box { lo, .. }, MapField::LoY) => Some(&mut lo[1]),
        (SignalMap::Box { hi, .. }, MapField::HiX) => Some(&mut hi[0]),
        (SignalMap::Box { hi, .. }, MapField::HiY) => Some(&mut hi[1]),
        (SignalMap::Affine { bias, .. }, MapField::Bias) => Some(bias),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coverage_regions_follow_x_cov() {
        let mut base = SignalSet::<4>::new();
        base.push(
            "d_cov",
            SignalMap::Circle {
                x: 0,
                y: 1,
                centre: [0.0, 3.5],
                radius: 2.0,
            },
        )
        .unwrap();
        base.push(
            "d_obs",
            SignalMap::Circle {
                x: 0,
                y: 1,
                centre: [2.5, 9.0],
                radius: 1.5,
            },
        )
        .unwrap();
        let mut t = SignalTemplate::<4, 4>::fixed(base);
        t.push_term(EnvTerm {
            signal: 0,
            field: MapField::CentreX,
            env: 0,
            coeff: 1.0,
        })
        .unwrap();
        t.push_term(EnvTerm {
            signal: 1,
            field: MapField::CentreX,
            env: 0,
            coeff: 0.5,
        })
        .unwrap();
        t.check(4, 1).unwrap();
        let mut s = SignalSet::new();
        t.instantiate(&[6.0], 4, &mut s).unwrap();
        assert_eq!(
            s.map(0),
            Some(&SignalMap::Circle {
                x: 0,
                y: 1,
                centre: [6.0, 3.5],
                radius: 2.0
            })
        );
        assert_eq!(
            s.map(1),
            Some(&SignalMap::Circle {
                x: 0,
                y: 1,
                centre: [5.5, 9.0],
                radius: 1.5
            })
        );
        assert_eq!(t.check(4, 0), Err(SignalError::ComponentOutOfRange));
        assert_eq!(
            t.instantiate(&[f32::NAN], 4, &mut s),
            Err(SignalError::BadParameter)
        );
    }

    #[test]
    fn rejects_a_field_the_map_lacks() {
        let mut base = SignalSet::<2>::new();
        base.push("V", SignalMap::Component { index: 3 }).unwrap();
        let mut t = SignalTemplate::<2, 2>::fixed(base);
        t.push_term(EnvTerm {
            signal: 0,
            field: MapField::Radius,
            env: 0,
            coeff: 1.0,
        })
        .unwrap();
        assert_eq!(t.check(4, 1), Err(SignalError::BadParameter));
    }
}
