//! The tracker task's two schedules.
//!
//! [`HarnessCurriculum`]: each environment's support-harness strength is drawn from
//! [0, h_max] at reset, a share of them always at exactly 0; after every rollout h_max
//! steps down while the robots rarely fall and back up when they fall often, so training
//! ends on a robot that carries itself. The signal is falls per minute of simulated time
//! (the benchmark's `falls_per_min`): the share of ended episodes that failed would be
//! biased early on, when short failing episodes end first. [`StartSampler`]: episode start frames drawn per clip bin
//! in proportion to the bin's recent failure rate (BeyondMimic's adaptive sampling), mixed
//! with frame-uniform starts so no part of the corpus is forgotten. A bin's failure rate
//! is credited either to the bin an episode started in ([`StartCredit::Start`]) or, as
//! BeyondMimic does, to the bin it failed in ([`StartCredit::Failure`]): a walk that
//! always falls where it stops then sends starts to just before the stop instead of to
//! every bin that leads there.

use bodyhand_fileio::InvalidSetting;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HarnessCurriculum {
    /// h_max at the start of training (1 = the nominal harness).
    pub initial_max: f64,
    /// Share of resets whose strength is exactly 0.
    pub zero_share: f64,
    /// Change of h_max per iteration.
    pub step: f64,
    /// h_max is lowered while the iteration's falls per minute (terminations over
    /// simulated minutes) are at most this, raised when they exceed `raise_above`.
    pub lower_below: f64,
    pub raise_above: f64,
    /// Whose falls move h_max.
    pub signal: FallSignal,
}

/// The episodes whose falls per minute steer h_max.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FallSignal {
    /// Every environment's, the zero-strength share included.
    #[default]
    All,
    /// Only those of environments with some harness (strength > 0): the zero share falls
    /// at a rate h_max does not change, and counted in, it can hold h_max up while the
    /// supported robots no longer fall. Every environment's once h_max is 0.
    Supported,
}

impl Default for HarnessCurriculum {
    fn default() -> Self {
        HarnessCurriculum { initial_max: 1.0, zero_share: 0.25, step: 0.02, lower_below: 2.0, raise_above: 5.0, signal: FallSignal::All }
    }
}

impl HarnessCurriculum {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let unit = |name: &str, x: f64| {
            if (0.0..=1.0).contains(&x) {
                Ok(())
            } else {
                Err(InvalidSetting::new(format!("harness.{name}"), x, "must be in [0, 1]"))
            }
        };
        unit("initial_max", self.initial_max)?;
        unit("zero_share", self.zero_share)?;
        unit("step", self.step)?;
        for (name, x) in [("lower_below", self.lower_below), ("raise_above", self.raise_above)] {
            if !(x >= 0.0 && x.is_finite()) {
                return Err(InvalidSetting::new(format!("harness.{name}"), x, "must be a non-negative number of falls per minute"));
            }
        }
        if self.lower_below > self.raise_above {
            return Err(InvalidSetting::new(
                "harness.lower_below",
                self.lower_below,
                format!("must not exceed harness.raise_above = {}", self.raise_above),
            ));
        }
        Ok(())
    }

    /// The falls per minute that steer h_max, from those of every environment and those
    /// of the supported ones (None: no such steps this iteration).
    pub fn signal_of(&self, all: Option<f64>, supported: Option<f64>) -> Option<f64> {
        match self.signal {
            FallSignal::Supported if supported.is_some() => supported,
            FallSignal::All | FallSignal::Supported => all,
        }
    }

    /// The next h_max after an iteration with these falls per minute (None: nothing ran).
    pub fn next_max(&self, h_max: f64, falls_per_min: Option<f64>) -> f64 {
        match falls_per_min {
            Some(f) if f <= self.lower_below => (h_max - self.step).max(0.0),
            Some(f) if f > self.raise_above => (h_max + self.step).min(1.0),
            _ => h_max,
        }
    }

    /// The largest strength a reset can draw under this h_max: 0 when every reset is at 0
    /// (`zero_share` 1), however far the steering has moved h_max. What logs report.
    pub fn applied_max(&self, h_max: f64) -> f64 {
        if self.zero_share >= 1.0 {
            0.0
        } else {
            h_max
        }
    }

    /// A reset's strength from two uniform draws in [0, 1).
    pub fn draw(&self, h_max: f64, u_zero: f64, u: f64) -> f64 {
        if u_zero < self.zero_share {
            0.0
        } else {
            u * h_max
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartSampling {
    /// Length of a start bin (s).
    pub bin_s: f64,
    /// Share of starts drawn uniformly over all frames.
    pub uniform_share: f64,
    /// Weight of the newest outcome in a bin's failure average.
    pub decay: f64,
    /// Probability of starting at a clip's first frame.
    pub first_frame_prob: f64,
    /// Which bin an episode's outcome is credited to.
    pub credit: StartCredit,
    /// With [`StartCredit::Failure`]: the share of the next bin's failure rate added to a
    /// bin's weight, so starts also land one bin ahead of a failure (BeyondMimic's
    /// one-bin kernel, λ = 0.8).
    pub lead_weight: f64,
}

impl StartSampling {
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        if !(self.bin_s > 0.0) {
            return Err(InvalidSetting::new("start_sampling.bin_s", self.bin_s, "must be positive"));
        }
        for (name, v) in [("uniform_share", self.uniform_share), ("first_frame_prob", self.first_frame_prob)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(InvalidSetting::new(format!("start_sampling.{name}"), v, "must be in [0, 1]"));
            }
        }
        if !(self.decay > 0.0 && self.decay <= 1.0) {
            return Err(InvalidSetting::new("start_sampling.decay", self.decay, "must be in (0, 1]"));
        }
        if !(self.lead_weight >= 0.0) {
            return Err(InvalidSetting::new("start_sampling.lead_weight", self.lead_weight, "must be non-negative"));
        }
        Ok(())
    }
}

/// Where [`StartSampler::record`] credits an episode's outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartCredit {
    /// The start bin gets the episode's outcome (failed or not).
    #[default]
    Start,
    /// Every bin the episode ran through gets "survived", the bin it failed in gets
    /// "failed": each bin's average is then the rate of failing there once reached.
    Failure,
}

impl Default for StartSampling {
    fn default() -> Self {
        StartSampling { bin_s: 1.0, uniform_share: 0.3, decay: 0.1, first_frame_prob: 0.05, credit: StartCredit::Start, lead_weight: 0.8 }
    }
}

/// Per (clip, bin) failure averages and the start distribution they give.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartSampler {
    pub cfg: StartSampling,
    /// Frames per bin.
    bin_frames: usize,
    /// [clip] → number of start frames (frames − 2).
    starts: Vec<usize>,
    /// [clip][bin] failure average in [0, 1].
    failure: Vec<Vec<f64>>,
    /// Cumulative sampling weights over all bins, rebuilt by `refresh`.
    cumulative: Vec<f64>,
}

impl StartSampler {
    pub fn new(cfg: StartSampling, clip_frames: &[usize], fps: f64) -> StartSampler {
        let bin_frames = ((cfg.bin_s * fps).round() as usize).max(1);
        let starts: Vec<usize> = clip_frames.iter().map(|f| f.saturating_sub(2).max(1)).collect();
        let failure = starts.iter().map(|s| vec![0.0; s.div_ceil(bin_frames)]).collect();
        let mut s = StartSampler { cfg, bin_frames, starts, failure, cumulative: Vec::new() };
        s.refresh();
        s
    }

    /// Rebuilds the distribution from the failure averages (once per rollout).
    pub fn refresh(&mut self) {
        let total_frames: f64 = self.starts.iter().sum::<usize>() as f64;
        let total_failure: f64 =
            (0..self.failure.len()).flat_map(|c| (0..self.failure[c].len()).map(move |b| (c, b))).map(|(c, b)| self.weight(c, b)).sum();
        self.cumulative.clear();
        let mut acc = 0.0;
        for (c, bins) in self.failure.iter().enumerate() {
            for b in 0..bins.len() {
                let frames = (self.starts[c] - b * self.bin_frames).min(self.bin_frames) as f64;
                let uniform = frames / total_frames;
                let adaptive = if total_failure > 0.0 { self.weight(c, b) / total_failure } else { uniform };
                acc += self.cfg.uniform_share * uniform + (1.0 - self.cfg.uniform_share) * adaptive;
                self.cumulative.push(acc);
            }
        }
    }

    /// (clip, start frame) from three uniform draws in [0, 1).
    pub fn sample(&self, u_first: f64, u_bin: f64, u_frame: f64) -> (usize, usize) {
        let total = *self.cumulative.last().unwrap_or(&1.0);
        let i = self.cumulative.partition_point(|c| *c <= u_bin * total).min(self.cumulative.len() - 1);
        let (mut clip, mut bin) = (0, i);
        while bin >= self.failure[clip].len() {
            bin -= self.failure[clip].len();
            clip += 1;
        }
        if u_first < self.cfg.first_frame_prob {
            return (clip, 0);
        }
        let lo = bin * self.bin_frames;
        let n = (self.starts[clip] - lo).min(self.bin_frames);
        (clip, lo + ((u_frame * n as f64) as usize).min(n - 1))
    }

    /// A bin's adaptive weight before normalization.
    fn weight(&self, clip: usize, bin: usize) -> f64 {
        let bins = &self.failure[clip];
        match self.cfg.credit {
            StartCredit::Start => bins[bin],
            StartCredit::Failure => bins[bin] + self.cfg.lead_weight * bins.get(bin + 1).copied().unwrap_or(0.0),
        }
    }

    fn bin_of(&self, clip: usize, frame: usize) -> usize {
        (frame / self.bin_frames).min(self.failure[clip].len() - 1)
    }

    /// Records how an episode that started at frame `start` of `clip` and ended at frame
    /// `end` went.
    pub fn record(&mut self, clip: usize, start: usize, end: usize, failed: bool) {
        let decay = self.cfg.decay;
        let update = |f: &mut f64, failed: bool| *f += decay * (if failed { 1.0 } else { 0.0 } - *f);
        let first = self.bin_of(clip, start);
        match self.cfg.credit {
            StartCredit::Start => update(&mut self.failure[clip][first], failed),
            StartCredit::Failure => {
                let last = self.bin_of(clip, end.max(start));
                for b in first..=last {
                    update(&mut self.failure[clip][b], failed && b == last);
                }
            }
        }
    }

    /// Mean failure average over bins (for the log).
    pub fn mean_failure(&self) -> f64 {
        let n: usize = self.failure.iter().map(Vec::len).sum();
        self.failure.iter().flatten().sum::<f64>() / n.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn harness_max_walks_down_on_survival_and_up_on_failure() {
        let c = HarnessCurriculum::default();
        assert_eq!(c.next_max(0.5, Some(1.5)), 0.48);
        assert_eq!(c.next_max(0.01, Some(0.0)), 0.0);
        assert_eq!(c.next_max(0.5, Some(6.0)), 0.52);
        assert_eq!(c.next_max(0.5, Some(3.0)), 0.5);
        assert_eq!(c.next_max(0.5, None), 0.5);
        assert_eq!(c.draw(0.8, 0.1, 0.9), 0.0);
        assert!((c.draw(0.8, 0.5, 0.5) - 0.4).abs() < 1e-12);
    }

    #[test]
    fn failing_bins_are_sampled_more() {
        let cfg = StartSampling { bin_s: 1.0, uniform_share: 0.2, decay: 0.5, first_frame_prob: 0.0, ..Default::default() };
        let mut s = StartSampler::new(cfg, &[202, 102], 50.0);
        for _ in 0..10 {
            s.record(1, 60, 90, true);
        }
        s.refresh();
        let hits = (0..1000).filter(|i| s.sample(0.5, (*i as f64 + 0.5) / 1000.0, 0.5).0 == 1).count();
        // Clip 1's second bin now carries the adaptive share (80%) plus its uniform part.
        assert!(hits > 800, "{hits}");
        let (c, f) = s.sample(0.5, 0.999, 0.999);
        assert_eq!(c, 1);
        assert!((50..100).contains(&f), "{f}");
    }

    #[test]
    fn failure_credit_sends_starts_to_the_failing_bin_and_the_one_before() {
        let cfg = StartSampling {
            bin_s: 1.0,
            uniform_share: 0.0,
            decay: 0.5,
            first_frame_prob: 0.0,
            credit: StartCredit::Failure,
            lead_weight: 0.5,
        };
        let mut s = StartSampler::new(cfg, &[302], 50.0);
        // Episodes from frame 10 that always fail in bin 4 (frames 200-249) and others
        // from bin 2 that reach the clip's end.
        for _ in 0..10 {
            s.record(0, 10, 220, true);
            s.record(0, 120, 300, false);
        }
        s.refresh();
        let mut hits = [0usize; 7];
        for i in 0..1000 {
            let (_, f) = s.sample(0.5, (i as f64 + 0.5) / 1000.0, 0.5);
            hits[f / 50] += 1;
        }
        // Bin 4 carries its own rate, bin 3 half of it, bins 0-2 and 5 (survived) ~none.
        assert!(hits[4] > 600 && hits[3] > 250, "{hits:?}");
        assert!(hits[0] + hits[1] + hits[2] + hits[5] < 20, "{hits:?}");

        // Start credit on the same episodes: bin 0 (where the failing ones start) gets
        // the starts, not the bin they fail in.
        let mut t = StartSampler::new(StartSampling { credit: StartCredit::Start, ..cfg }, &[302], 50.0);
        for _ in 0..10 {
            t.record(0, 10, 220, true);
            t.record(0, 120, 300, false);
        }
        t.refresh();
        let (_, f) = t.sample(0.5, 0.5, 0.5);
        assert!(f < 50, "{f}");
    }

    #[test]
    fn start_sampling_settings_are_checked() {
        assert!(StartSampling::default().validate().is_ok());
        let e = StartSampling { decay: 0.0, ..Default::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("start_sampling.decay"), "{e}");
        let e = StartSampling { lead_weight: f64::NAN, ..Default::default() }.validate().unwrap_err();
        assert!(e.to_string().contains("start_sampling.lead_weight"), "{e}");
        let parsed: StartSampling = toml::from_str("credit = \"failure\"").unwrap();
        assert_eq!(parsed.credit, StartCredit::Failure);
        assert!(toml::from_str::<StartSampling>("credit = \"end\"").is_err());
    }
}
