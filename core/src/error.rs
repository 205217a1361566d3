//! The error of a configuration value, which every layer's checks return: the key path of the
//! value and what was expected. It sits below every other module so that the layers can use it
//! without depending on [`crate::config`], which depends on them.

/// A validation failure: the key path (e.g. `plant.hardware.torque_limit`) and what was expected.
/// Checks of a sub-table return the path relative to that table (empty: the table itself) and
/// the caller places it with [`ConfigError::under`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", self.display())]
pub struct ConfigError {
    pub path: String,
    pub message: String,
}

impl ConfigError {
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        Self {
            path: path.into(),
            message: message.into(),
        }
    }
    /// An error about the value itself (no key path yet).
    pub fn value(message: impl Into<String>) -> Self {
        Self::new("", message)
    }
    /// The same error seen from the table `prefix` (`prefix.path`, or `prefix` for the table
    /// itself).
    pub fn under(self, prefix: &str) -> Self {
        let path = match (prefix.is_empty(), self.path.is_empty()) {
            (true, _) => self.path,
            (false, true) => prefix.to_string(),
            (false, false) if self.path.starts_with('[') => format!("{prefix}{}", self.path),
            (false, false) => format!("{prefix}.{}", self.path),
        };
        Self { path, ..self }
    }
    fn display(&self) -> String {
        if self.path.is_empty() {
            self.message.clone()
        } else {
            format!("{}: {}", self.path, self.message)
        }
    }
}
