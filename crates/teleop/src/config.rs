//! The runtime configuration file (configs/teleop.toml): buffer, link monitor, safety,
//! input plausibility and loop settings. Every section and key is optional; missing ones take the
//! defaults, which are the values the shipped file spells out.

use crate::buffer::BufferConfig;
use crate::link::LinkConfig;
use crate::protocol::PlausibleBody;
use crate::safety::SafetyConfig;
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
#[error("{file}: {message}")]
pub struct ConfigError {
    pub file: PathBuf,
    pub message: String,
}

impl TeleopConfig {
    pub fn validate(&self) -> Result<(), String> {
        self.buffer.validate()?;
        self.link.validate()?;
        self.safety.validate()?;
        self.input.validate()?;
        if !(self.loop_.stream_end_s.is_finite() && self.loop_.stream_end_s >= 0.0) {
            return Err(format!("loop.stream_end_s = {} must be >= 0", self.loop_.stream_end_s));
        }
        if self.loop_.max_datagrams_per_tick == 0 {
            return Err("loop.max_datagrams_per_tick must be at least 1".into());
        }
        Ok(())
    }

    pub fn parse(text: &str) -> Result<TeleopConfig, String> {
        let cfg: TeleopConfig = toml::from_str(text).map_err(|e| format!("invalid teleop config: {}", e.message().trim()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn load(path: &Path) -> Result<TeleopConfig, ConfigError> {
        let err = |message: String| ConfigError { file: path.to_path_buf(), message };
        let text = std::fs::read_to_string(path).map_err(|e| err(format!("cannot read: {e}")))?;
        TeleopConfig::parse(&text).map_err(err)
    }
}
