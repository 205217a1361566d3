//! Pure core of the Pendubot throw-and-catch stack.
//!
//! Everything here is a deterministic function of state, parameters and time: no I/O, no
//! clocks, no threads, no DDS. The offline simulator (`sim`) and the ROS 2 nodes run this same
//! code. Layers, bottom up: [`model`] → [`laws`] → [`supervisor`] (+ [`observers`]) →
//! [`plant`] (simulated hardware) → [`sim`] (closed loop); [`design`] computes what the
//! supervisor needs for a given plant and assembles the controller [`stages`] of a scenario
//! from it; [`config`] holds the validated configuration types and [`error`] the error of a
//! configuration value that every layer's checks return.

pub mod config;
pub mod design;
pub mod error;
pub mod laws;
pub mod linalg;
pub mod model;
pub mod mpc;
pub mod observers;
pub mod plant;
pub mod rng;
pub mod sim;
pub mod stages;
pub mod supervisor;
