//! Control laws of seed 002 §III: catch (κ_u, κ_r), bootstrap (κ_e), throws (α), reset (κ_0).
//! Each is a function of the estimated state (and, for throws, of the time since they began).

pub mod lqr;
pub mod pfl;
pub mod reset;
pub mod set;
pub mod throw;

use serde::{Deserialize, Serialize};

/// The law a logic mode applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// κ_u — LQR catch at the upright.
    KappaU,
    /// κ_r — LQR catch at rest.
    KappaR,
    /// κ_e — energy removal (damping injection).
    KappaE,
    /// α_{ur→r} — throw down from A_ur.
    AlphaUrR,
    /// α_{ru→r} — throw down from A_ru.
    AlphaRuR,
    /// α_{r→u} — throw up.
    AlphaRU,
    /// κ_0 — reset / calibration (zero torque).
    #[serde(rename = "kappa_0")]
    Kappa0,
}

#[cfg(test)]
mod tests {
    use super::Law;
    #[test]
    fn serde_names_are_the_law_names() {
        for law in Law::ALL {
            let yaml = serde_yaml::to_string(&law).unwrap();
            assert_eq!(yaml.trim(), law.name());
            assert_eq!(Law::from_name(law.name()), Some(law));
        }
    }
}

impl Law {
    pub const ALL: [Law; 7] = [
        Law::KappaU,
        Law::KappaR,
        Law::KappaE,
        Law::AlphaUrR,
        Law::AlphaRuR,
        Law::AlphaRU,
        Law::Kappa0,
    ];
    /// The law named as by [`Law::name`].
    pub fn from_name(name: &str) -> Option<Law> {
        Law::ALL.into_iter().find(|l| l.name() == name)
    }
    pub fn name(self) -> &'static str {
        match self {
            Self::KappaU => "kappa_u",
            Self::KappaR => "kappa_r",
            Self::KappaE => "kappa_e",
            Self::AlphaUrR => "alpha_ur_r",
            Self::AlphaRuR => "alpha_ru_r",
            Self::AlphaRU => "alpha_r_u",
            Self::Kappa0 => "kappa_0",
        }
    }
}

/// κ_e: `u = −λ ⟨∇W_r, g⟩ = −λ φ̇1` (for this plant the inner product is φ̇1).
#[inline]
pub fn energy_removal(lambda: f64, x: &crate::model::State) -> f64 {
    -lambda * x[1]
}
