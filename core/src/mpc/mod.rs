//! Nonlinear MPC and moving-horizon estimation (seed 004, SPEC §5–6), pure core.
//!
//! * [`qp`] — the stage-structured QP of multiple shooting and the [`qp::QpSolver`] trait;
//!   [`riccati`] (structure-exploiting interior point, allocation-free) and [`clarabel_qp`]
//!   (reference) implement it.
//! * [`nmpc`] — the controller: OCP, real-time iteration split into `prepare` / `feedback`.
//! * [`nmhe`] — the moving-horizon estimator (RTI, arrival cost).
//! * [`timing`] — a timed NMHE + NMPC closed loop (clock passed in) for `pendubot bench mpc`.
//! * [`config`] — validated configuration of both.

//!
//! ## Readings of SPEC §6 / seed 004 chosen here
//! * **Coordinates.** SPEC's (φ1 from the upward vertical, φ2 relative); seed 004's q1 is
//!   measured from the horizontal (q1 = φ1 + π/2), so its ↓↓ = (−π/2, 0) is our (±π, 0).
//! * **Rate augmentation, discretized.** z = [φ1, φ̇1, φ2, φ̇2, u] with u the torque of the
//!   previous interval; interval k applies u_k⁺ = u_k + Ts·u̇_k held constant (zero-order
//!   hold, exactly what the driver and the RK4 plant do) instead of a torque ramp inside the
//!   interval. The bound |u| ≤ limit applies to every applied torque u_1..u_N; |u̇| ≤ rate is
//!   optional. The embedded u_0 is the torque actually applied (`set_applied_torque`).
//! * **Integrator.** One explicit RK4 step per interval (seed 004: implicit Gauss–Legendre of
//!   order 2), sensitivities exact for that discrete map.
//! * **Cost.** Residual [cos φ1, sin φ1, φ̇1, cos θ2, sin θ2, φ̇2, u] minus the target's, with
//!   θ2 = φ1 + φ2 (absolute angle of link 2; `link2_angle: relative` gives seed 004's q2).
//!   Terminal weights = stage weights (seed 004: P_C = Q_C). Swing weights: seed 004's Q_C1,
//!   R_C1 with the rate model; balance: its Q_C2 (given for ↓↑) with R = 0.75 (see
//!   [`WeightSet::seed004_balance`]).
//! * **Weight switching.** Seed 004's if-then rules are not given: swing → balance when both
//!   wrapped angle errors (φ1 and θ2) are below `switch_radius` (0.3 rad), back when one
//!   exceeds `switch_exit_radius` (0.8 rad); a new target restarts from the swing set.
//! * **Forced equilibria.** Link 2 vertical, u_ref = −θ4 g sin φ1 (±1.26 N·m for the P-1 at
//!   φ1 = ±π/4; seed 004's ±0.52 N·m is its own rig).
//! * **φ1 bounds.** Seed 004's −3π ≤ q1 ≤ 0 protects its cable; the default here is
//!   ±4π around the zero of φ1, so that no equilibrium branch lies on a bound (with ±3π the
//!   sequence ↓↑ → ↑↑ (reached at φ1 = 2π) → ↓↓ went for φ1 = 3π, on the bound, and did not
//!   settle). Estimates are taken modulo 2π nearest the plan.
//! * **First guess.** From rest the cos/sin cost has zero gradient: the first plan is a
//!   rollout of `initial_push` (1 N·m for 0.2 s) towards the target side.
//! * **NMHE.** Inputs are decision variables with seed 004's R_E; velocity and torque boxes;
//!   arrival cost EKF-style by default (seed 004 had none; `arrival: {kind: none}` is its).

pub mod clarabel_qp;
pub mod config;
pub mod nmhe;
pub mod nmpc;
pub mod ocp;
pub mod qp;
pub mod riccati;
pub mod setpoint;
pub mod timing;

pub use config::{ArrivalCost, Link2Angle, NmheConfig, NmpcChange, NmpcConfig, QpSolverKind, WeightSet};
pub use nmhe::{Nmhe, NmheStats};
pub use nmpc::{AugState, Nmpc, NmpcStats, Plan, Target, WeightMode};
pub use setpoint::{Setpoint, SetpointTarget, SetpointTracker};

#[cfg(test)]
mod nmhe_tests;
#[cfg(test)]
mod nmpc_tests;
#[cfg(test)]
mod qp_tests;
