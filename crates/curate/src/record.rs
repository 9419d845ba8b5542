//! The per-clip, per-stage decision record (one JSON object per line of decisions.jsonl).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Kept,
    Repaired,
    Rejected,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Decision {
    pub clip: String,
    pub stage: String,
    pub verdict: Verdict,
    /// Why: "ok", or the rule that fired (e.g. "hard_event", "self_collision").
    pub reason: String,
    /// The figures that decided it, SI units (m, rad, s) unless the name says otherwise.
    pub figures: BTreeMap<String, f64>,
}

impl Decision {
    pub fn new(stage: &str, verdict: Verdict, reason: impl Into<String>, figures: &[(&str, f64)]) -> Decision {
        Decision {
            clip: String::new(),
            stage: stage.to_string(),
            verdict,
            reason: reason.into(),
            figures: figures.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        }
    }
    pub fn rejected(&self) -> bool {
        self.verdict == Verdict::Rejected
    }
}
