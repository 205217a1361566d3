//! The core's error type: one per layer below it ([`ConfigError`] for configuration values,
//! [`DesignError`] for making, reading and using designs), joined here for the functions that
//! can fail in more than one layer (e.g. [`crate::design::Design::assemble`]).

use crate::config::ConfigError;
use crate::design::DesignError;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A configuration value is invalid (key path and expectation).
    #[error("{0}")]
    Config(#[from] ConfigError),
    /// A design could not be made, or does not fit what it is used for.
    #[error("{0}")]
    Design(#[from] DesignError),
}
