//! The action gate's window features (design.md §10.2), from human body and hand positions only.
//!
//! Every body quantity is taken in the frame's own heading-aligned root frame (origin at
//! the pelvis, x forward, z up, heading from the hip line), so walking, turning or where
//! the clip stands in the world cannot look like arm or leg motion; foot heights are world
//! heights, which a rotation about z and a translation leave unchanged up to a shift.

use bodyhand_motion::canonical::{HumanFrame, FINGERTIPS};

const PELVIS: usize = 0;
const L_HIP: usize = 1;
const R_HIP: usize = 2;
const KNEES: [usize; 2] = [4, 5];
const ANKLES: [usize; 2] = [7, 8];
const SHOULDERS: [usize; 2] = [16, 17];
const ELBOWS: [usize; 2] = [18, 19];
const WRISTS: [usize; 2] = [20, 21];

/// The seven features of one window, raw (SI) or normalized to [0, 1].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct FeatureValues {
    /// Raw: window mean of the larger wrist offset from its hanging point, arm lengths.
    pub workspace: f64,
    /// Raw: the larger norm of a wrist's per-axis P90−P10 ranges, root frame (m).
    pub wrist_activity: f64,
    /// Raw: the largest P90−P10 range of a fingertip-to-wrist distance (m).
    pub finger_activity: f64,
    /// Raw: P10 of the inter-wrist distance (m). Normalized: the proximity (1 = close).
    pub bimanual_proximity: f64,
    /// Raw: the largest norm of a knee's or ankle's per-axis P90−P10 ranges relative to
    /// the pelvis, root frame (m).
    pub leg_range: f64,
    /// Raw: the larger P90−P10 range of the ankle heights (m).
    pub foot_swing: f64,
    /// Raw: negated regularized left–right correlation of the ankles' forward offsets.
    pub alternation: f64,
}

/// Raw window measurements (metres, alternation unitless) and their normalized values.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct GateFeatures {
    pub raw: FeatureValues,
    pub normalized: FeatureValues,
}

/// Per-frame quantities in the frame's heading-aligned root frame.
#[derive(Debug, Clone, Copy, Default)]
struct FrameLocal {
    wrist: [[f64; 3]; 2],
    tip_dist: [[f64; 5]; 2],
    /// Knees then ankles, left then right.
    leg: [[f64; 3]; 4],
    ankle_height: [f64; 2],
    inter_wrist: f64,
    workspace: f64,
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

impl FrameLocal {
    fn of(f: &HumanFrame) -> FrameLocal {
        let p = f.body_pos[PELVIS];
        let lat = sub(f.body_pos[L_HIP], f.body_pos[R_HIP]);
        let h = (lat[0] * lat[0] + lat[1] * lat[1]).sqrt();
        // Y left: forward = left × up. A degenerate hip line keeps the world axes.
        let (ux, uy) = if h > 1e-9 { (lat[0] / h, lat[1] / h) } else { (0.0, 1.0) };
        let local = |w: [f64; 3]| {
            let v = sub(w, p);
            [uy * v[0] - ux * v[1], ux * v[0] + uy * v[1], v[2]]
        };
        let mut out = FrameLocal::default();
        for s in 0..2 {
            out.wrist[s] = local(f.body_pos[WRISTS[s]]);
            let kp = &f.hands[s].keypoints;
            for (i, &tip) in FINGERTIPS.iter().enumerate() {
                out.tip_dist[s][i] = norm(sub(kp[tip], kp[0]));
            }
            out.leg[s] = local(f.body_pos[KNEES[s]]);
            out.leg[2 + s] = local(f.body_pos[ANKLES[s]]);
            out.ankle_height[s] = f.body_pos[ANKLES[s]][2];
        }
        out.inter_wrist = norm(sub(f.body_pos[WRISTS[0]], f.body_pos[WRISTS[1]]));
        out.workspace = (0..2).map(|s| reach_from_hang(f, s)).fold(0.0, f64::max);
        out
    }
}

/// How far wrist `s` is from where the hanging arm would put it (straight below the
/// shoulder), in arm lengths: about 0.1 hanging relaxed (elbow slightly bent, hand off
/// the thigh), about 0.3 at the peak of a walking arm swing,
/// 0.5–1.0 reaching forward or working in front of the chest. Measured against the
/// subject's own arm, so a short and a tall operator reaching alike score alike.
fn reach_from_hang(f: &HumanFrame, s: usize) -> f64 {
    let (sh, el, wr) = (f.body_pos[SHOULDERS[s]], f.body_pos[ELBOWS[s]], f.body_pos[WRISTS[s]]);
    let arm = norm(sub(el, sh)) + norm(sub(wr, el));
    if arm < 1e-6 {
        return 0.0;
    }
    norm(sub(wr, [sh[0], sh[1], sh[2] - arm])) / arm
}

/// Linear-interpolation percentile `q` in [0, 1] of `v`, sorted in place.
fn percentile_sorted(v: &[f64], q: f64) -> f64 {
    let pos = q * (v.len() - 1) as f64;
    let i = pos.floor() as usize;
    let a = pos - i as f64;
    if i + 1 >= v.len() {
        v[v.len() - 1]
    } else {
        v[i] + a * (v[i + 1] - v[i])
    }
}

/// Preallocated buffers for one window; computing features allocates nothing.
#[derive(Debug, Clone)]
pub struct FeatureScratch {
    frames: Vec<FrameLocal>,
    series: Vec<f64>,
}

impl FeatureScratch {
    pub fn new(window: usize) -> FeatureScratch {
        FeatureScratch { frames: vec![FrameLocal::default(); window], series: vec![0.0; window] }
    }

    /// P90 − P10 of `value(frame)` over the window.
    fn range(&mut self, value: impl Fn(&FrameLocal) -> f64) -> f64 {
        self.series.iter_mut().zip(&self.frames).for_each(|(s, f)| *s = value(f));
        self.series.sort_unstable_by(f64::total_cmp);
        percentile_sorted(&self.series, 0.9) - percentile_sorted(&self.series, 0.1)
    }

    /// Norm of the per-axis P90 − P10 ranges of a point.
    fn range3(&mut self, point: impl Fn(&FrameLocal) -> [f64; 3]) -> f64 {
        let r = [0, 1, 2].map(|k| self.range(|f| point(f)[k]));
        norm(r)
    }

    /// Raw features of the window `frame(0..n)`.
    pub fn measure<'a>(&mut self, n: usize, frame: impl Fn(usize) -> &'a HumanFrame, alternation_scale: f64) -> FeatureValues {
        debug_assert_eq!(n, self.frames.len());
        for k in 0..n {
            self.frames[k] = FrameLocal::of(frame(k));
        }
        let workspace = self.frames.iter().map(|f| f.workspace).sum::<f64>() / n as f64;
        let wrist_activity = (0..2).map(|s| self.range3(|f| f.wrist[s])).fold(0.0, f64::max);
        let mut finger_activity = 0.0f64;
        for s in 0..2 {
            for i in 0..5 {
                finger_activity = finger_activity.max(self.range(|f| f.tip_dist[s][i]));
            }
        }
        self.series.iter_mut().zip(&self.frames).for_each(|(s, f)| *s = f.inter_wrist);
        self.series.sort_unstable_by(f64::total_cmp);
        let inter_wrist_p10 = percentile_sorted(&self.series, 0.1);
        let leg_range = (0..4).map(|j| self.range3(|f| f.leg[j])).fold(0.0, f64::max);
        let foot_swing = (0..2).map(|s| self.range(|f| f.ankle_height[s])).fold(0.0, f64::max);
        FeatureValues {
            workspace,
            wrist_activity,
            finger_activity,
            bimanual_proximity: inter_wrist_p10,
            leg_range,
            foot_swing,
            alternation: self.alternation(alternation_scale),
        }
    }

    /// −cov(l, r) / sqrt((var l + a²)(var r + a²)) of the ankles' forward offsets: −1 ..
    /// 1, near 1 when the feet move in antiphase by much more than `a`.
    fn alternation(&self, a: f64) -> f64 {
        let n = self.frames.len() as f64;
        let (ml, mr) = self.frames.iter().fold((0.0, 0.0), |acc, f| (acc.0 + f.leg[2][0] / n, acc.1 + f.leg[3][0] / n));
        let (mut cov, mut vl, mut vr) = (0.0, 0.0, 0.0);
        for f in &self.frames {
            let (dl, dr) = (f.leg[2][0] - ml, f.leg[3][0] - mr);
            cov += dl * dr / n;
            vl += dl * dl / n;
            vr += dr * dr / n;
        }
        -cov / ((vl + a * a) * (vr + a * a)).sqrt()
    }
}
