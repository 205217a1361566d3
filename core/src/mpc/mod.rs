//! Nonlinear MPC and moving-horizon estimation (seed 004, SPEC §5–6), pure core.
//!
//! * [`qp`] — the stage-structured QP of multiple shooting and the [`qp::QpSolver`] trait;
//!   [`riccati`] (structure-exploiting interior point, allocation-free) and [`clarabel_qp`]
//!   (reference) implement it.

pub mod clarabel_qp;
pub mod qp;
pub mod riccati;

#[cfg(test)]
mod qp_tests;
