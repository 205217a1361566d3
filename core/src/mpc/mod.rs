//! Nonlinear MPC and moving-horizon estimation (seed 004, SPEC §5–6), pure core.
//!
//! * [`qp`] — the stage-structured QP of multiple shooting and the [`qp::QpSolver`] trait;
//!   [`riccati`] (structure-exploiting interior point, allocation-free) and [`clarabel_qp`]
//!   (reference) implement it.
//! * [`nmpc`] — the controller: OCP, real-time iteration split into `prepare` / `feedback`.
//! * [`nmhe`] — the moving-horizon estimator (RTI, arrival cost).
//! * [`timing`] — a timed NMHE + NMPC closed loop (clock passed in) for `pendubot bench mpc`.
//! * [`config`] — validated configuration of both.

pub mod clarabel_qp;
pub mod config;
pub mod nmhe;
pub mod nmpc;
pub mod qp;
pub mod riccati;
pub mod timing;

pub use config::{ArrivalCost, Link2Angle, NmheConfig, NmpcConfig, QpSolverKind, WeightSet};
pub use nmhe::{Nmhe, NmheStats};
pub use nmpc::{AugState, Nmpc, NmpcStats, Plan, Target, WeightMode};

#[cfg(test)]
mod nmhe_tests;
#[cfg(test)]
mod nmpc_tests;
#[cfg(test)]
mod qp_tests;
