//! Control laws of seed 002 §III: catch (κ_u, κ_r), bootstrap (κ_e), throws (α), reset (κ_0).
//! Each is a function of the estimated state (and, for throws, of the time since they began).

pub mod lqr;
pub mod mpc;
pub mod pfl;
pub mod reset;
pub mod reswing;
pub mod set;
pub mod throw;

use crate::error::ConfigError;
use serde::{Deserialize, Serialize};
use throw::ThrowKind;

/// The law a logic mode applies. Serialized as its seed name ([`Law::name`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "&'static str", try_from = "String")]
pub enum Law {
    /// κ_u — LQR catch at the upright.
    KappaU,
    /// κ_r — LQR catch at rest.
    KappaR,
    /// κ_e — energy removal (damping injection).
    KappaE,
    /// α — one of the throws (α_{r→u}, α_{ur→r}, α_{ru→r}).
    Throw(ThrowKind),
    /// κ_0 — reset / calibration (zero torque).
    Kappa0,
    /// The NMPC catch at the upright ([`mpc`]); replaces κ_u when `controller.catch_law: nmpc`.
    Mpc,
    /// The re-swing to the upright from any state (q = 3, [`reswing`]; `controller.reswing`).
    Reswing,
}

impl From<Law> for &'static str {
    fn from(l: Law) -> &'static str {
        l.name()
    }
}

impl TryFrom<String> for Law {
    type Error = ConfigError;
    fn try_from(name: String) -> Result<Self, ConfigError> {
        Law::from_name(&name).ok_or_else(|| {
            let names: Vec<&str> = Law::EVERY.iter().map(|l| l.name()).collect();
            ConfigError::value(format!(
                "unknown law {name:?}: expected one of {}",
                names.join(", ")
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::Law;
    #[test]
    fn serde_names_are_the_law_names() {
        for law in Law::EVERY {
            let yaml = serde_yaml::to_string(&law).unwrap();
            assert_eq!(yaml.trim(), law.name());
            assert_eq!(Law::from_name(law.name()), Some(law));
        }
    }
}

impl Law {
    /// Every law, the optional ones ([`Law::Mpc`], [`Law::Reswing`], last) included.
    pub const EVERY: [Law; 9] = [
        Law::KappaU,
        Law::KappaR,
        Law::KappaE,
        Law::Throw(ThrowKind::DownFromUr),
        Law::Throw(ThrowKind::DownFromRu),
        Law::Throw(ThrowKind::Up),
        Law::Kappa0,
        Law::Mpc,
        Law::Reswing,
    ];
    /// The laws of seed 002's hybrid controller, which every controller graph must serve: all
    /// but the optional last one.
    pub const ALL: [Law; 7] = {
        let mut all = [Law::KappaU; 7];
        let mut i = 0;
        while i < 7 {
            all[i] = Law::EVERY[i];
            i += 1;
        }
        all
    };
    /// The law named as by [`Law::name`].
    pub fn from_name(name: &str) -> Option<Law> {
        Law::EVERY.into_iter().find(|l| l.name() == name)
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::KappaU => "kappa_u",
            Self::KappaR => "kappa_r",
            Self::KappaE => "kappa_e",
            Self::Throw(k) => k.name(),
            Self::Kappa0 => "kappa_0",
            Self::Mpc => "nmpc",
            Self::Reswing => "nmpc_reswing",
        }
    }
}

/// κ_e: `u = −λ ⟨∇W_r, g⟩ = −λ φ̇1` (for this plant the inner product is φ̇1).
#[inline]
pub fn energy_removal(lambda: f64, x: &crate::model::State) -> f64 {
    -lambda * x[1]
}

/// The torque to apply: `u` clipped to ±`lim`; a non-finite value is no command (0).
#[inline]
pub fn finite_within(u: f64, lim: f64) -> f64 {
    if u.is_finite() {
        u.clamp(-lim, lim)
    } else {
        0.0
    }
}
