//! The runtime configuration file (configs/teleop.toml): buffer, link monitor, safety,
//! input plausibility and loop settings. Every section and key is optional; missing ones take the
//! defaults, which are the values the shipped file spells out.

use crate::buffer::BufferConfig;
use crate::link::LinkConfig;
use crate::protocol::PlausibleBody;
use crate::safety::SafetyConfig;
use bodyhand_fileio::InvalidSetting;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// After the stream was live, stop once it has been lost this long (s); 0 = never.
    pub stream_end_s: f64,
    /// Most datagrams read and checked per tick, so a flood cannot stall the loop.
    pub max_datagrams_per_tick: usize,
    /// Past that budget, at most this many more pending datagrams are read and dropped
    /// unchecked (counted as flood overflow), so a backlog drains within a few ticks
    /// instead of delaying every later packet; the rest wait for the next tick.
    pub max_discard_per_tick: usize,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig { stream_end_s: 3.0, max_datagrams_per_tick: 256, max_discard_per_tick: 1024 }
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TeleopConfig {
    pub buffer: BufferConfig,
    pub link: LinkConfig,
    pub safety: SafetyConfig,
    /// Bounds of a plausible operator: packets outside them are invalid frames.
    pub input: PlausibleBody,
    #[serde(rename = "loop")]
    pub loop_: LoopConfig,
}

#[derive(Debug, thiserror::Error)]
#[error("{file}: {problem}")]
pub struct ConfigError {
    pub file: PathBuf,
    pub problem: ConfigProblem,
}

/// What is wrong with a teleop config's text.
#[derive(Debug, thiserror::Error)]
pub enum ConfigProblem {
    #[error("cannot read: {0}")]
    Read(#[from] std::io::Error),
    #[error("invalid teleop config: {0}")]
    Syntax(String),
    #[error(transparent)]
    Setting(#[from] InvalidSetting),
}

impl TeleopConfig {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        self.buffer.validate()?;
        self.link.validate()?;
        self.safety.validate()?;
        self.input.validate()?;
        if !(self.loop_.stream_end_s.is_finite() && self.loop_.stream_end_s >= 0.0) {
            return Err(InvalidSetting::new("loop.stream_end_s", self.loop_.stream_end_s, "must be >= 0"));
        }
        if self.loop_.max_datagrams_per_tick == 0 {
            return Err(InvalidSetting::new("loop.max_datagrams_per_tick", self.loop_.max_datagrams_per_tick, "must be at least 1"));
        }
        Ok(())
    }

    pub fn parse(text: &str) -> Result<TeleopConfig, ConfigProblem> {
        let cfg: TeleopConfig = toml::from_str(text).map_err(|e| ConfigProblem::Syntax(e.message().trim().to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn load(path: &Path) -> Result<TeleopConfig, ConfigError> {
        let err = |problem: ConfigProblem| ConfigError { file: path.to_path_buf(), problem };
        let text = std::fs::read_to_string(path).map_err(|e| err(ConfigProblem::Read(e)))?;
        TeleopConfig::parse(&text).map_err(err)
    }
}
