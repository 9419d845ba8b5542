//! Empirical observation normalization as in rsl_rl: running mean and (population)
//! variance over every observation seen in training, applied as (x - mean) / (std + 1e-2),
//! frozen when the policy is evaluated or exported.

use serde::{Deserialize, Serialize};

/// Added to the standard deviation, as rsl_rl does, so constant inputs stay finite.
pub const NORM_EPS: f64 = 1e-2;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    pub mean: Vec<f64>,
    pub var: Vec<f64>,
    pub count: u64,
    /// When false the normalizer is the identity (rsl_rl's `empirical_normalization = False`).
    pub enabled: bool,
    #[serde(skip)]
    batch_mean: Vec<f64>,
    #[serde(skip)]
    batch_var: Vec<f64>,
}

impl Normalizer {
    pub fn new(dim: usize, enabled: bool) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 0, enabled, batch_mean: vec![0.0; dim], batch_var: vec![0.0; dim] }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Folds a batch of rows (`rows x dim`, row-major) into the running statistics.
    pub fn update(&mut self, batch: &[f32]) {
        let d = self.dim();
        if !self.enabled || d == 0 || batch.is_empty() {
            return;
        }
        let n = batch.len() / d;
        self.batch_mean.resize(d, 0.0);
        self.batch_var.resize(d, 0.0);
        self.batch_mean.iter_mut().for_each(|m| *m = 0.0);
        self.batch_var.iter_mut().for_each(|v| *v = 0.0);
        for row in batch.chunks_exact(d) {
            for (m, &x) in self.batch_mean.iter_mut().zip(row) {
                *m += x as f64;
            }
        }
        self.batch_mean.iter_mut().for_each(|m| *m /= n as f64);
        for row in batch.chunks_exact(d) {
            for ((v, &m), &x) in self.batch_var.iter_mut().zip(&self.batch_mean).zip(row) {
                let e = x as f64 - m;
                *v += e * e;
            }
        }
        self.batch_var.iter_mut().for_each(|v| *v /= n as f64);
        self.count += n as u64;
        let rate = n as f64 / self.count as f64;
        for i in 0..d {
            let delta = self.batch_mean[i] - self.mean[i];
            self.mean[i] += rate * delta;
            self.var[i] += rate * (self.batch_var[i] - self.var[i] + delta * (self.batch_mean[i] - self.mean[i]));
        }
    }

    /// Normalizes `rows x dim` values from `src` into `dst`.
    pub fn apply(&self, src: &[f32], dst: &mut [f32]) {
        let d = self.dim();
        if !self.enabled {
            dst.copy_from_slice(src);
            return;
        }
        if d == 0 {
            return;
        }
        for (s, t) in src.chunks_exact(d).zip(dst.chunks_exact_mut(d)) {
            for i in 0..d {
                t[i] = ((s[i] as f64 - self.mean[i]) / (self.var[i].sqrt() + NORM_EPS)) as f32;
            }
        }
    }

    /// These statistics for a rearranged input (see `input_rows`): component `i` takes
    /// those of component `rows[i]`; a new component (None) starts from the mean and
    /// variance of its column in `fresh` (`rows x rows.len()` observations, the run's
    /// first), or 0 and 1 without any.
    pub fn with_inputs(&self, rows: &[Option<usize>], fresh: &[f32]) -> Normalizer {
        let d = rows.len();
        let n = fresh.len().checked_div(d).unwrap_or(0);
        let mut out = Normalizer::new(d, self.enabled);
        out.count = self.count;
        for (i, r) in rows.iter().enumerate() {
            match *r {
                Some(j) => (out.mean[i], out.var[i]) = (self.mean[j], self.var[j]),
                None if n > 0 => {
                    let col = || fresh.chunks_exact(d).map(|row| row[i] as f64);
                    let mean = col().sum::<f64>() / n as f64;
                    (out.mean[i], out.var[i]) = (mean, col().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64);
                }
                None => {}
            }
        }
        out
    }

    /// Per-component scale and offset with normalized = (x - offset) * scale; used to fold
    /// the normalization into an exported network's first layer.
    pub fn affine(&self) -> (Vec<f64>, Vec<f64>) {
        if !self.enabled {
            return (vec![1.0; self.dim()], vec![0.0; self.dim()]);
        }
        let scale = self.var.iter().map(|v| 1.0 / (v.sqrt() + NORM_EPS)).collect();
        (scale, self.mean.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn running_statistics_equal_whole_data_statistics() {
        let d = 3;
        let data: Vec<f32> = (0..60).map(|i| ((i * 37 % 11) as f32) * 0.3 - (i % 3) as f32).collect();
        let mut n = Normalizer::new(d, true);
        for chunk in data.chunks(d * 4) {
            n.update(chunk);
        }
        let rows = data.len() / d;
        for c in 0..d {
            let col: Vec<f64> = data.chunks(d).map(|r| r[c] as f64).collect();
            let mean = col.iter().sum::<f64>() / rows as f64;
            let var = col.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / rows as f64;
            assert!((n.mean[c] - mean).abs() < 1e-12, "mean {c}");
            assert!((n.var[c] - var).abs() < 1e-12, "var {c}: {} vs {var}", n.var[c]);
        }
        assert_eq!(n.count, rows as u64);
    }

    #[test]
    fn disabled_normalizer_is_identity() {
        let mut n = Normalizer::new(2, false);
        n.update(&[5.0, 7.0, 9.0, 1.0]);
        let mut out = [0.0; 2];
        n.apply(&[3.0, -4.0], &mut out);
        assert_eq!(out, [3.0, -4.0]);
    }

    #[test]
    fn rearranged_inputs_keep_old_statistics_and_start_new_ones_from_data() {
        let mut n = Normalizer::new(2, true);
        n.update(&[1.0, 10.0, 3.0, 30.0]);
        // New layout: [new, old 1, old 0].
        let rows = [None, Some(1), Some(0)];
        let fresh = [4.0, 0.0, 0.0, 8.0, 0.0, 0.0];
        let m = n.with_inputs(&rows, &fresh);
        assert_eq!((m.mean[1], m.var[1]), (n.mean[1], n.var[1]));
        assert_eq!((m.mean[2], m.var[2]), (n.mean[0], n.var[0]));
        assert_eq!((m.mean[0], m.var[0]), (6.0, 4.0));
        assert_eq!(m.count, n.count);
        let empty = n.with_inputs(&rows, &[]);
        assert_eq!((empty.mean[0], empty.var[0]), (0.0, 1.0));
    }
}
