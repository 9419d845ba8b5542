//! Per-frame hand retargeting: human keypoints → palm-frame vectors → DexPilot targets
//! (distance switching with hysteresis) → bounded solve warm-started from the previous
//! frame → low-pass filtered joint targets.

use crate::config::{BetaMode, HandsConfig};
use crate::kinematics::{HandFk, HandKinematics, KinematicsError, MAX_HAND_DOF};
use crate::objective::{Objective, VectorKind, VectorSpec, MAX_VECTORS};
use crate::palm_frame::{human_palm_frame, Degenerate};
use crate::solver::{solve_bounded, SolveStats, SolverSettings};
use bodyhand_motion::canonical::{HandFrame, FINGERTIPS};
use bodyhand_robot::{Robot, FINGER_NAMES};

/// What one frame's solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepReport {
    /// Set when the keypoints were unusable and the previous output was held.
    pub held: Option<Degenerate>,
    pub iterations: usize,
    pub accepted: usize,
    pub initial_cost: f64,
    pub final_cost: f64,
    /// Hysteresis state of each finger's thumb pair (thumb slot unused).
    pub close: [bool; 5],
}

/// Mean wrist→fingertip bone-chain length (wrist → joint 1 → 2 → 3 → tip) of a human
/// hand, a pose-invariant measure of its size; `None` for unusable keypoints.
pub fn human_hand_length(keypoints: &[[f64; 3]; 21]) -> Option<f64> {
    if keypoints.iter().flatten().any(|v| !v.is_finite()) {
        return None;
    }
    let mut total = 0.0;
    for f in 0..5 {
        let mut prev = keypoints[0];
        for k in 1..=4 {
            let p = keypoints[4 * f + k];
            total += crate::kinematics::norm(crate::kinematics::sub(p, prev));
            prev = p;
        }
    }
    let mean = total / 5.0;
    (mean > 0.02).then_some(mean)
}

/// The DexPilot retargeter of one robot hand.
#[derive(Debug, Clone)]
pub struct HandRetargeter {
    side: String,
    right: bool,
    kin: HandKinematics,
    obj: Objective,
    settings: SolverSettings,
    cfg: HandsConfig,
    beta: f64,
    close: [bool; 5],
    solution: [f64; MAX_HAND_DOF],
    output: [f64; MAX_HAND_DOF],
    started: bool,
    fk: HandFk,
}

fn finger_index(name: &str) -> usize {
    FINGER_NAMES.iter().position(|f| *f == name).expect("finger names are validated with the config")
}

impl HandRetargeter {
    /// Retargeter for `robot.hands[hand_index]`.
    pub fn new(robot: &Robot, hand_index: usize, cfg: &HandsConfig) -> Result<HandRetargeter, KinematicsError> {
        cfg.validate().map_err(|e| KinematicsError(e.to_string()))?;
        let hand = robot
            .hands
            .get(hand_index)
            .ok_or_else(|| KinematicsError(format!("robot '{}' has no hand #{hand_index} in its profile", robot.name)))?;
        let kin = HandKinematics::from_robot_with_couplings(robot, hand, &cfg.couplings)?;
        // The configured vector set, kept to the fingers this hand has.
        let has = kin.present();
        let mut specs = Vec::with_capacity(MAX_VECTORS);
        for f in cfg.vectors.palm_to_tip.iter().map(|f| finger_index(f)).filter(|&f| has[f]) {
            specs.push(VectorSpec { kind: VectorKind::PalmToTip, from: None, to: f });
        }
        for f in cfg.vectors.thumb_to_finger.iter().map(|f| finger_index(f)).filter(|&f| has[f]) {
            specs.push(VectorSpec { kind: VectorKind::ThumbToFinger, from: Some(0), to: f });
        }
        for [a, b] in &cfg.vectors.finger_to_finger {
            let (a, b) = (finger_index(a), finger_index(b));
            if has[a] && has[b] {
                specs.push(VectorSpec { kind: VectorKind::FingerToFinger, from: Some(a), to: b });
            }
        }
        if specs.is_empty() {
            return Err(KinematicsError(format!(
                "hand '{}': none of the hand config's vectors names only fingers this hand has",
                hand.side
            )));
        }
        let mut obj = Objective::new(&specs, cfg.regularization.gamma, cfg.regularization.rest);
        let n = kin.ndof();
        obj.q_rest[..n].copy_from_slice(kin.rest());
        let mut r = HandRetargeter {
            side: hand.side.clone(),
            right: hand.side == "right",
            obj,
            settings: SolverSettings {
                max_iterations: cfg.solver.max_iterations,
                relative_tolerance: cfg.solver.relative_tolerance,
                initial_damping: cfg.solver.initial_damping,
            },
            cfg: cfg.clone(),
            beta: 1.0,
            close: [false; 5],
            solution: [0.0; MAX_HAND_DOF],
            output: [0.0; MAX_HAND_DOF],
            started: false,
            fk: HandFk::default(),
            kin,
        };
        r.beta = match cfg.scaling.mode {
            BetaMode::Fixed => cfg.scaling.beta,
            BetaMode::Reference | BetaMode::Subject => r.robot_hand_length() / cfg.scaling.reference_hand_length_m,
        };
        r.reset();
        Ok(r)
    }

    /// Back to the rest pose with no history (a new clip or operator).
    pub fn reset(&mut self) {
        let n = self.kin.ndof();
        self.solution[..n].copy_from_slice(self.kin.rest());
        self.output = self.solution;
        self.close = [false; 5];
        self.started = false;
    }

    pub fn side(&self) -> &str {
        &self.side
    }
    pub fn kinematics(&self) -> &HandKinematics {
        &self.kin
    }
    pub fn objective(&self) -> &Objective {
        &self.obj
    }
    pub fn settings(&self) -> &SolverSettings {
        &self.settings
    }
    pub fn beta(&self) -> f64 {
        self.beta
    }
    /// Mean wrist→fingertip bone-chain length of the robot hand (m).
    pub fn robot_hand_length(&self) -> f64 {
        self.kin.mean_chain_length()
    }
    /// The current joint targets (the hand's joints, profile order).
    pub fn output(&self) -> &[f64] {
        &self.output[..self.kin.ndof()]
    }

    /// In "subject" scaling mode, sets β from the subject's measured hand length (m);
    /// other modes keep their β. Returns the β in use.
    pub fn calibrate_to_subject(&mut self, human_hand_length_m: f64) -> f64 {
        if self.cfg.scaling.mode == BetaMode::Subject && human_hand_length_m.is_finite() && human_hand_length_m > 0.02 {
            self.beta = self.robot_hand_length() / human_hand_length_m;
        }
        self.beta
    }

    /// Sets this frame's vector targets and weights from the human keypoints (already in
    /// the palm frame: wrist at the origin, tips in `tips`), updating the hysteresis.
    fn set_targets(&mut self, tips: &[[f64; 3]; 5]) {
        let th = &self.cfg.thresholds;
        let w = &self.cfg.weights;
        for i in 0..self.obj.nvec {
            let s = self.obj.specs[i];
            if s.kind == VectorKind::ThumbToFinger {
                let d = crate::kinematics::norm(crate::kinematics::sub(tips[s.to], tips[0]));
                self.close[s.to] = if self.close[s.to] { d <= th.exit_m } else { d < th.enter_m };
            }
        }
        for i in 0..self.obj.nvec {
            let s = self.obj.specs[i];
            let base = s.from.map(|f| tips[f]).unwrap_or([0.0; 3]);
            let v = crate::kinematics::sub(tips[s.to], base);
            let d = crate::kinematics::norm(v);
            let unit = if d > 1e-12 { [v[0] / d, v[1] / d, v[2] / d] } else { [0.0; 3] };
            let far = [self.beta * v[0], self.beta * v[1], self.beta * v[2]];
            let (weight, target) = match s.kind {
                VectorKind::PalmToTip => (w.palm_to_tip, far),
                VectorKind::ThumbToFinger if self.close[s.to] => {
                    (w.thumb_close, [th.thumb_target_m * unit[0], th.thumb_target_m * unit[1], th.thumb_target_m * unit[2]])
                }
                VectorKind::FingerToFinger if self.close[s.from.unwrap_or(0)] && self.close[s.to] => {
                    (w.finger_close, [th.finger_target_m * unit[0], th.finger_target_m * unit[1], th.finger_target_m * unit[2]])
                }
                _ => (w.far, far),
            };
            self.obj.weights[i] = weight;
            self.obj.targets[i] = target;
        }
    }

    /// Retargets one frame. Unusable keypoints leave the output unchanged (the rest pose
    /// before the first good frame) and say why in the report.
    pub fn step(&mut self, hand: &HandFrame) -> StepReport {
        self.step_with_stats(hand).0
    }

    /// [`step`](Self::step), also returning the solver's statistics (cost trace) when a
    /// solve ran.
    pub fn step_with_stats(&mut self, hand: &HandFrame) -> (StepReport, Option<SolveStats>) {
        let held =
            |why, close| StepReport { held: Some(why), iterations: 0, accepted: 0, initial_cost: f64::NAN, final_cost: f64::NAN, close };
        let palm = match human_palm_frame(&hand.keypoints, self.right) {
            Ok(p) => p,
            Err(why) => return (held(why, self.close), None),
        };
        let mut tips = [[0.0; 3]; 5];
        for (f, &k) in FINGERTIPS.iter().enumerate() {
            tips[f] = palm.to_local(hand.keypoints[k]);
        }
        self.set_targets(&tips);
        let n = self.kin.ndof();
        self.obj.q_prev[..n].copy_from_slice(&self.solution[..n]);
        let mut q = self.solution;
        let stats = solve_bounded(&self.obj, &self.kin, &mut q[..n], &self.settings, &mut self.fk);
        if q[..n].iter().any(|v| !v.is_finite()) || !stats.final_cost().is_finite() {
            return (held(Degenerate::NonFinite, self.close), Some(stats));
        }
        self.solution = q;
        let alpha = if self.started { self.cfg.filter.alpha } else { 1.0 };
        let (lower, upper) = (self.kin.lower(), self.kin.upper());
        for k in 0..n {
            // A convex combination of in-range values, clamped against rounding.
            self.output[k] = (alpha * q[k] + (1.0 - alpha) * self.output[k]).clamp(lower[k], upper[k]);
        }
        self.started = true;
        let report = StepReport {
            held: None,
            iterations: stats.iterations,
            accepted: stats.accepted,
            initial_cost: stats.initial_cost(),
            final_cost: stats.final_cost(),
            close: self.close,
        };
        (report, Some(stats))
    }
}

/// Both hands of a robot: canonical `[left, right]` hand frames in, the profile's
/// `hand_joints` vector (32 for ao29) out.
#[derive(Debug, Clone)]
pub struct BimanualRetargeter {
    pub hands: Vec<HandRetargeter>,
    /// For each retargeter, its index into the canonical `[left, right]` hands and its
    /// joint range in the output vector.
    slots: Vec<(usize, std::ops::Range<usize>)>,
    ndof: usize,
}

impl BimanualRetargeter {
    pub fn new(robot: &Robot, cfg: &HandsConfig) -> Result<BimanualRetargeter, KinematicsError> {
        if robot.hands.is_empty() {
            return Err(KinematicsError(format!("robot '{}' has no [hands] in its profile", robot.name)));
        }
        let mut hands = Vec::new();
        let mut slots = Vec::new();
        for (i, h) in robot.hands.iter().enumerate() {
            let human = match h.side.as_str() {
                "left" => 0,
                "right" => 1,
                other => return Err(KinematicsError(format!("hand side '{other}' is neither left nor right"))),
            };
            hands.push(HandRetargeter::new(robot, i, cfg)?);
            slots.push((human, h.joints.clone()));
        }
        Ok(BimanualRetargeter { hands, slots, ndof: robot.hand_joints.len() })
    }

    /// Length of the output vector (the profile's hand joints).
    pub fn ndof(&self) -> usize {
        self.ndof
    }

    /// Index into the canonical `[left, right]` hands that retargeter `i` reads.
    pub fn human_hand_of(&self, i: usize) -> usize {
        self.slots[i].0
    }

    pub fn reset(&mut self) {
        self.hands.iter_mut().for_each(HandRetargeter::reset);
    }

    /// Sets β of each hand from the subject's hands over a clip (median measured
    /// length of each hand; "subject" mode only). Returns the β per retargeter.
    pub fn calibrate_to_subject(&mut self, frames: &[[HandFrame; 2]]) -> Vec<f64> {
        let mut betas = Vec::new();
        for (r, (human, _)) in self.hands.iter_mut().zip(&self.slots) {
            let mut lengths: Vec<f64> = frames.iter().filter_map(|f| human_hand_length(&f[*human].keypoints)).collect();
            let beta = if lengths.is_empty() {
                r.beta()
            } else {
                lengths.sort_by(f64::total_cmp);
                r.calibrate_to_subject(lengths[lengths.len() / 2])
            };
            betas.push(beta);
        }
        betas
    }

    /// Retargets one frame into `out` (length `ndof()`); one report per retargeter.
    pub fn step(&mut self, human: &[HandFrame; 2], out: &mut [f64], reports: &mut [StepReport]) {
        for (i, r) in self.hands.iter_mut().enumerate() {
            let (h, range) = &self.slots[i];
            reports[i] = r.step(&human[*h]);
            out[range.clone()].copy_from_slice(r.output());
        }
    }
}
