//! Stage: density-aware selection. Descriptors are percentile-normalized over the
//! candidates; the distance is a group-weighted L1 (each group's mean absolute
//! difference, weighted). Down to the target, clips are removed from the densest
//! neighbourhood: mirrored copies first, then the less dynamic member of the closest
//! pair (a near-duplicate when closer than `near_duplicate_distance`).

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The weight of each descriptor group (`descriptors::GROUPS`) in the selection distance.
/// A config file names them in a table (`[selection.group_weights]`, a missing group
/// weighs 1) or, as older files do, lists all eight in `GROUPS` order. Written as that
/// list, so the folders' fingerprints do not change with the spelling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupWeights {
    pub locomotion: f64,
    pub posture: f64,
    pub gait: f64,
    pub workspace: f64,
    pub joint_range: f64,
    pub dynamics: f64,
    pub periodicity: f64,
    pub symmetry: f64,
}

impl Default for GroupWeights {
    fn default() -> Self {
        GroupWeights::from_array([1.0; 8])
    }
}

impl GroupWeights {
    /// The weights in `descriptors::GROUPS` order.
    pub fn as_array(&self) -> [f64; 8] {
        [self.locomotion, self.posture, self.gait, self.workspace, self.joint_range, self.dynamics, self.periodicity, self.symmetry]
    }

    pub fn from_array(w: [f64; 8]) -> GroupWeights {
        let [locomotion, posture, gait, workspace, joint_range, dynamics, periodicity, symmetry] = w;
        GroupWeights { locomotion, posture, gait, workspace, joint_range, dynamics, periodicity, symmetry }
    }
}

impl Serialize for GroupWeights {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.as_array().serialize(s)
    }
}

impl<'de> Deserialize<'de> for GroupWeights {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<GroupWeights, D::Error> {
        use crate::descriptors::GROUPS;
        // A map reads only from a table, so a short list cannot pass as one.
        #[derive(Deserialize)]
        #[serde(untagged, expecting = "a table of descriptor-group weights, or a list of all eight in GROUPS order")]
        enum Spelled {
            List([f64; 8]),
            Table(std::collections::BTreeMap<String, f64>),
        }
        match Spelled::deserialize(d)? {
            Spelled::List(w) => Ok(GroupWeights::from_array(w)),
            Spelled::Table(t) => {
                let mut w = GroupWeights::default().as_array();
                for (name, v) in t {
                    let i = GROUPS.iter().position(|g| *g == name).ok_or_else(|| {
                        serde::de::Error::custom(format!("unknown descriptor group '{name}' (known: {})", GROUPS.join(", ")))
                    })?;
                    w[i] = v;
                }
                Ok(GroupWeights::from_array(w))
            }
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectConfig {
    /// Weights of the descriptor groups.
    pub group_weights: GroupWeights,
    /// Closest-pair distance below which the removal counts as a near-duplicate (at
    /// least 1.5 percentile steps, 1.5/(n-1), for small corpora).
    pub near_duplicate_distance: f64,
}

impl Default for SelectConfig {
    fn default() -> Self {
        SelectConfig { group_weights: GroupWeights::default(), near_duplicate_distance: 0.05 }
    }
}

#[derive(Debug, Clone)]
pub struct Candidate {
    pub hours: f64,
    pub mirrored: bool,
    /// Mean joint speed (rad/s); the less dynamic of two close clips goes.
    pub dynamic: f64,
    pub values: Vec<f64>,
}

#[derive(Debug, Clone, Copy)]
pub enum Target {
    Clips(usize),
    Hours(f64),
}

#[derive(Debug, Clone)]
pub struct Selection {
    /// Per candidate: None when kept, else why it was removed and its nearest-neighbour distance.
    pub removed: Vec<Option<(&'static str, f64)>>,
    /// Median over non-constant descriptors of retained/input 5–95 % percentile range.
    pub coverage_ratio: f64,
    pub non_constant_descriptors: usize,
}

/// The `p`-th percentile (nearest rank) of `v`, which it sorts; `v` must not be empty.
pub fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[(((p / 100.0) * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)]
}

/// Percentile rank (0..1, ties averaged) of every value within its descriptor column.
pub fn percentile_normalize(cands: &[Candidate]) -> Vec<Vec<f64>> {
    let n = cands.len();
    let d = cands.first().map_or(0, |c| c.values.len());
    let mut out = vec![vec![0.5; d]; n];
    if n < 2 {
        return out;
    }
    for k in 0..d {
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|&a, &b| cands[a].values[k].total_cmp(&cands[b].values[k]));
        let mut i = 0;
        while i < n {
            let mut j = i;
            while j + 1 < n && cands[idx[j + 1]].values[k] == cands[idx[i]].values[k] {
                j += 1;
            }
            let rank = (i + j) as f64 / 2.0 / (n - 1) as f64;
            for &c in &idx[i..=j] {
                out[c][k] = rank;
            }
            i = j + 1;
        }
    }
    out
}

struct Metric {
    /// Per descriptor, its weight / (group size * total weight).
    w: Vec<f64>,
}

impl Metric {
    fn new(groups: &[usize], weights: &[f64; 8]) -> Metric {
        let mut size = [0usize; 8];
        for &g in groups {
            size[g] += 1;
        }
        let total: f64 = (0..8).filter(|&g| size[g] > 0).map(|g| weights[g]).sum::<f64>().max(1e-12);
        Metric { w: groups.iter().map(|&g| weights[g] / (size[g] as f64 * total)).collect() }
    }
    fn dist(&self, a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).zip(&self.w).map(|((x, y), w)| w * (x - y).abs()).sum()
    }
}

/// `groups[k]` is descriptor k's group index. Returns which candidates go and why.
pub fn select(cands: &[Candidate], groups: &[usize], cfg: &SelectConfig, target: Option<Target>) -> Selection {
    let n = cands.len();
    let p = percentile_normalize(cands);
    let metric = Metric::new(groups, &cfg.group_weights.as_array());
    let mut alive = vec![true; n];
    let mut removed: Vec<Option<(&'static str, f64)>> = vec![None; n];
    let nearest = |i: usize, alive: &[bool]| -> (usize, f64) {
        (0..n)
            .filter(|&j| j != i && alive[j])
            .map(|j| (j, metric.dist(&p[i], &p[j])))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap_or((i, f64::INFINITY))
    };
    let mut nn: Vec<(usize, f64)> = (0..n).map(|i| nearest(i, &alive)).collect();
    let (mut count, mut hours) = (n, cands.iter().map(|c| c.hours).sum::<f64>());
    let over = |count: usize, hours: f64| match target {
        Some(Target::Clips(k)) => count > k,
        Some(Target::Hours(h)) => hours > h + 1e-12,
        None => false,
    };
    // Percentile ranks are quantized by 1/(n-1): a copy one rank away in every
    // descriptor is as close as two clips can be in a small corpus.
    let dup = cfg.near_duplicate_distance.max(1.5 / (n.max(2) - 1) as f64);
    while count > 1 && over(count, hours) {
        let densest =
            |filter: &dyn Fn(usize) -> bool| (0..n).filter(|&i| alive[i] && filter(i)).min_by(|&a, &b| nn[a].1.total_cmp(&nn[b].1));
        let (victim, why) = match densest(&|i| cands[i].mirrored) {
            Some(m) => (m, "mirror"),
            None => {
                let a = densest(&|_| true).expect("count > 1");
                let b = nn[a].0;
                let v = if cands[b].dynamic < cands[a].dynamic { b } else { a };
                (v, if nn[a].1 < dup { "near_duplicate" } else { "density" })
            }
        };
        alive[victim] = false;
        removed[victim] = Some((why, nn[victim].1));
        count -= 1;
        hours -= cands[victim].hours;
        for i in 0..n {
            if alive[i] && nn[i].0 == victim {
                nn[i] = nearest(i, &alive);
            }
        }
    }
    let all: Vec<&[f64]> = cands.iter().map(|c| c.values.as_slice()).collect();
    let kept: Vec<&[f64]> = (0..n).filter(|&i| alive[i]).map(|i| cands[i].values.as_slice()).collect();
    let mut ratios: Vec<f64> = coverage(&all, &kept).iter().filter_map(|c| c.ratio()).collect();
    let non_constant = ratios.len();
    let coverage_ratio = if ratios.is_empty() { 1.0 } else { pct(&mut ratios, 50.0) };
    Selection { removed, coverage_ratio, non_constant_descriptors: non_constant }
}

/// One descriptor's 5–95 % percentile range over the input and over the retained clips.
#[derive(Debug, Clone, Copy)]
pub struct Coverage {
    pub input: [f64; 2],
    pub retained: [f64; 2],
    pub input_min_max: [f64; 2],
}

impl Coverage {
    /// Retained-to-input range ratio; None for a constant descriptor.
    pub fn ratio(&self) -> Option<f64> {
        let range_in = self.input[1] - self.input[0];
        (range_in > 1e-12).then(|| (self.retained[1] - self.retained[0]) / range_in)
    }
}

/// Per descriptor (column of the value rows), its coverage; `kept` may be empty.
pub fn coverage(input: &[&[f64]], kept: &[&[f64]]) -> Vec<Coverage> {
    let d = input.first().map_or(0, |v| v.len());
    let range = |rows: &[&[f64]], k: usize| -> [f64; 2] {
        if rows.is_empty() {
            return [0.0, 0.0];
        }
        let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        [pct(&mut v, 5.0), pct(&mut v, 95.0)]
    };
    (0..d)
        .map(|k| {
            let (lo, hi) = input.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| (lo.min(r[k]), hi.max(r[k])));
            Coverage { input: range(input, k), retained: range(kept, k), input_min_max: [lo, hi] }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn group_weights_read_by_name_or_as_a_list_and_are_written_as_the_list() {
        let named: SelectConfig = toml::from_str("[group_weights]\ngait = 2.0\nsymmetry = 0.5\n").unwrap();
        assert_eq!(named.group_weights.as_array(), [1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.5]);
        let listed: SelectConfig = toml::from_str("group_weights = [1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.5]\n").unwrap();
        assert_eq!(listed.group_weights, named.group_weights);
        assert_eq!(serde_json::to_value(named.group_weights).unwrap(), serde_json::json!([1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 1.0, 0.5]));
        assert!(toml::from_str::<SelectConfig>("[group_weights]\ngaits = 2.0\n").is_err(), "a misspelt group is refused");
        assert!(toml::from_str::<SelectConfig>("group_weights = [1.0, 2.0]\n").is_err(), "a list names all eight");
    }
}
