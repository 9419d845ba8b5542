//! Smooth scalar profiles for choreography: every transition is a quintic ease (zero
//! velocity and acceleration at both ends), so tracks built from them are C2 and the
//! motions they drive are smooth at any sampling rate.

/// Quintic smoothstep on [0, 1], clamped outside.
pub fn ease(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (u * (u * 6.0 - 15.0) + 10.0)
}

/// A C2 bump on [0, 1] peaking at 1 for u = 0.5, zero (with zero slope and curvature)
/// at and outside the ends.
pub fn bump(u: f64) -> f64 {
    if !(0.0..=1.0).contains(&u) {
        return 0.0;
    }
    64.0 * (u * (1.0 - u)).powi(3)
}

/// Smooth minimum (log-sum-exp, C-infinity): within `k·ln 2` below `min(a, b)`, equal to
/// it when they differ by many `k`.
pub fn smin(a: f64, b: f64, k: f64) -> f64 {
    let m = a.min(b);
    m - k * (1.0 + (-(a - b).abs() / k).exp()).ln()
}

/// A scalar track: keyframes `(time, value)` joined by quintic eases, constant outside.
#[derive(Debug, Clone, Default)]
pub struct Track {
    keys: Vec<(f64, f64)>,
}

impl Track {
    pub fn constant(v: f64) -> Track {
        Track { keys: vec![(0.0, v)] }
    }

    /// Appends a key; times must not decrease (a key at an earlier time is moved to the
    /// last key's time, which keeps the track well formed).
    pub fn key(&mut self, t: f64, v: f64) {
        let t = self.keys.last().map_or(t, |&(lt, _)| t.max(lt));
        self.keys.push((t, v));
    }

    /// Holds the last value until `t` (or the last key, if later), then eases to `v`
    /// over `dur`.
    pub fn ease_to(&mut self, t: f64, dur: f64, v: f64) {
        let last = self.last();
        let t = self.keys.last().map_or(t, |&(lt, _)| t.max(lt));
        self.key(t, last);
        self.key(t + dur, v);
    }

    pub fn last(&self) -> f64 {
        self.keys.last().map_or(0.0, |k| k.1)
    }

    pub fn eval(&self, t: f64) -> f64 {
        let k = &self.keys;
        if k.is_empty() {
            return 0.0;
        }
        if t <= k[0].0 {
            return k[0].1;
        }
        // First key strictly after t.
        let i = k.partition_point(|&(kt, _)| kt <= t);
        if i >= k.len() {
            return k[k.len() - 1].1;
        }
        let (t0, v0) = k[i - 1];
        let (t1, v1) = k[i];
        if t1 - t0 <= 1e-12 {
            return v1;
        }
        v0 + (v1 - v0) * ease((t - t0) / (t1 - t0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn track_is_continuous_and_hits_keys() {
        let mut tr = Track::constant(1.0);
        tr.ease_to(1.0, 0.5, 3.0);
        tr.ease_to(2.0, 1.0, -1.0);
        assert_eq!(tr.eval(0.5), 1.0);
        assert!((tr.eval(1.5) - 3.0).abs() < 1e-12);
        assert!((tr.eval(3.0) + 1.0).abs() < 1e-12);
        let mut prev = tr.eval(0.0);
        for i in 1..4000 {
            let v = tr.eval(i as f64 * 1e-3);
            assert!((v - prev).abs() < 0.01, "jump at {i}");
            prev = v;
        }
    }

    #[test]
    fn smin_is_min_far_apart_and_below_near() {
        assert!((smin(1.0, 2.0, 0.01) - 1.0).abs() < 1e-12);
        assert!(smin(1.0, 1.0, 0.1) < 1.0);
        assert!(bump(0.5) == 1.0 && bump(0.0) == 0.0 && bump(1.2) == 0.0);
    }
}
