//! The Pendubot plant model (SPEC §1–2): parameters, dynamics, energies, linearization, integrators.

pub mod derivatives;
pub mod dynamics;
pub mod energy;
pub mod identify;
pub mod integrate;
pub mod linearize;
pub mod params;

pub use energy::{Energies, Equilibrium};
pub use params::{Link, Params, ShoulderFriction};

/// State `x = [φ1, φ̇1, φ2, φ̇2]`: φ1 from the upward vertical, φ2 relative to link 1.
pub type State = [f64; 4];

/// Wraps an angle to (−π, π].
#[inline]
pub fn wrap_pi(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = (a + PI).rem_euclid(TAU) - PI;
    if r <= -PI {
        r + TAU
    } else {
        r
    }
}

/// Deviation of `x` from equilibrium `x_eq`, with angle differences wrapped so the nearest
/// equivalent of the equilibrium (angles modulo 2π) is used.
#[inline]
pub fn deviation(x: &State, x_eq: &State) -> State {
    [
        wrap_pi(x[0] - x_eq[0]),
        x[1] - x_eq[1],
        wrap_pi(x[2] - x_eq[2]),
        x[3] - x_eq[3],
    ]
}
