//! The one error every configuration file's `validate` returns: which setting is out of
//! bounds, the value it has, and what it must be. Loaders wrap it with the file's path,
//! so a user reads `configs/teleop.toml: link.fade_s = -1 must be a positive number of
//! seconds` and knows what to change.

use std::fmt::Display;

/// A setting whose value a stage cannot run with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value} {requirement}")]
pub struct InvalidSetting {
    /// Dotted path of the setting in its file, e.g. `link.fade_s`.
    pub key: String,
    /// The value as read.
    pub value: String,
    /// What the value must satisfy, phrased to follow "key = value", e.g. "must be positive".
    pub requirement: String,
}

impl InvalidSetting {
    pub fn new(key: impl Into<String>, value: impl Display, requirement: impl Into<String>) -> InvalidSetting {
        InvalidSetting { key: key.into(), value: value.to_string(), requirement: requirement.into() }
    }
}
