//! The live reference builder (design.md §13.3): what the offline plant's [`PlantReference`]
//! holds for a whole clip, made tick by tick from the teleop buffer's 25-frame human
//! window (15 past, current, 9 future) — so the live loop's [`Controller`] reads the
//! same kind of [`ReferenceWindow`] as evaluation and training.
//!
//! Each tick the newest window frame (current + 9) is retargeted — calibrated targets,
//! body IK warm-started from the previous newest solution — and pushed into a ring of
//! ten frames (now .. now + 9), so every frame is solved once, nine ticks before it is
//! commanded. Velocities are central differences over the ring, as the offline
//! reference's (`finite_difference_qvel`). The hand command (DexPilot) and the action
//! gate run on the current frame. When the window does not continue the ring (first
//! tick, a buffer resync), the ring is solved afresh.
//!
//! The curated clips evaluation and training replay are height-aligned (curation's
//! foot-height stage: one root-height shift puts the double-support soles on the floor).
//! The live reference applies the same shift, estimated by the same rule over the last
//! ten seconds of retargeted frames (`bodyhand_curate::align::StreamingAlign`): set on
//! the first tick from the ring's ten frames where they stand, then re-estimated every
//! half second and followed at a bounded rate, so the commanded root never jumps.
//!
//! Allocation-free per tick: every buffer is sized in `new`.
//!
//! [`PlantReference`]: crate::reference::PlantReference
//! [`Controller`]: crate::control::Controller

use crate::control::{ReferenceFrame, ReferenceWindow, HORIZON};
use crate::error::PlantError;
use crate::reference::{FrameGeometry, PlantSites, ReferenceKinematics};
use bodyhand_calibrate::{CalibratedTargets, Calibration, TargetGenerator};
use bodyhand_coordination::{ActionGate, GateConfig, GateMultipliers, PAST, WINDOW};
use bodyhand_curate::align::StreamingAlign;
use bodyhand_curate::config::{AlignConfig, RobotParts};
use bodyhand_curate::replay::Replay;
use bodyhand_hands::{BimanualRetargeter, HandsConfig, StepReport};
use bodyhand_motion::canonical::HumanFrame;
use bodyhand_retarget::{BodyIk, IkConfig};
use bodyhand_robot::Robot;
use nalgebra::{UnitQuaternion, Vector3};
use std::sync::Arc;

struct LiveFrame {
    human: HumanFrame,
    /// The retargeted posture as solved (the next frame's warm start).
    q_ref: Vec<f64>,
    /// `q_ref` with the floor alignment's root-height shift: what the controller reads.
    q_out: Vec<f64>,
    qvel_ref: Vec<f64>,
    /// Task-space reference, shifted with `q_out`.
    geometry: FrameGeometry,
    thumb: [[f64; 4]; 2],
    /// The shift `q_out` and `geometry` carry.
    applied: f64,
}

/// Frames of retargeted motion the live floor alignment estimates over (10 s at 50 Hz).
const ALIGN_WINDOW: usize = 500;
/// Ticks between re-estimates of the shift.
const ALIGN_EVERY: usize = 25;
/// Fastest change of the applied shift (m/s): a few millimetres take a fraction of a
/// second, well under the tracking bandwidth.
const ALIGN_RATE_M_S: f64 = 0.02;

/// Curation's foot-height alignment for the live stream.
struct FloorAlign {
    replay: Replay,
    estimator: StreamingAlign,
    low: Vec<f64>,
    centre: Vec<[f64; 3]>,
    /// The shift applied now and the one it moves toward (None: no estimate yet).
    shift: f64,
    target: Option<f64>,
    since_estimate: usize,
}

impl FloorAlign {
    fn new(robot: &Robot, parts: &RobotParts, cfg: &AlignConfig) -> Option<FloorAlign> {
        // A robot curation cannot align (no feet) is not aligned live either.
        let replay = Replay::new(robot, parts).ok()?;
        let feet = replay.feet();
        let estimator = StreamingAlign::new(cfg, 1.0 / crate::reward::CONTROL_DT, feet, ALIGN_WINDOW);
        Some(FloorAlign {
            replay,
            estimator,
            low: vec![0.0; feet],
            centre: vec![[0.0; 3]; feet],
            shift: 0.0,
            target: None,
            since_estimate: 0,
        })
    }

    fn push(&mut self, q: &[f64]) {
        self.replay.foot_sample(q, &mut self.low, &mut self.centre);
        self.estimator.push(&self.low, &self.centre);
        self.since_estimate += 1;
    }

    /// Re-estimates when due (`now`: at once) and moves the applied shift one tick.
    fn advance(&mut self, now: bool) {
        if now || self.since_estimate >= ALIGN_EVERY {
            self.since_estimate = 0;
            if let Some(t) = self.estimator.estimate() {
                if self.target.is_none() {
                    self.shift = t;
                }
                self.target = Some(t);
            }
        }
        if let Some(t) = self.target {
            let step = ALIGN_RATE_M_S * crate::reward::CONTROL_DT;
            self.shift += (t - self.shift).clamp(-step, step);
        }
    }
}

pub struct LiveReference {
    robot: Arc<Robot>,
    generator: TargetGenerator,
    ik: BodyIk,
    /// None for a hand-less robot.
    hands: Option<BimanualRetargeter>,
    reports: Vec<StepReport>,
    gate: ActionGate,
    targets: CalibratedTargets,
    ring: Vec<LiveFrame>,
    /// The retargeted posture of the frame just before `ring[0]` (central differences).
    before: Vec<f64>,
    filled: bool,
    q: Vec<f64>,
    prev: Vec<f64>,
    pos_err: Vec<f64>,
    ori_err: Vec<f64>,
    q_hand: Vec<f64>,
    gate_now: GateMultipliers,
    site_in_root: (Vector3<f64>, UnitQuaternion<f64>),
    kinematics: ReferenceKinematics,
    wrist_targets: [usize; 2],
    beta: f64,
    ik_iterations: usize,
    /// The first window's hands, to size β to the operator (preallocated).
    first_hands: Vec<[bodyhand_motion::canonical::HandFrame; 2]>,
    floor: Option<FloorAlign>,
}

impl LiveReference {
    pub fn new(
        robot: Arc<Robot>,
        calibration: &Calibration,
        hands_cfg: Option<&HandsConfig>,
        gate_cfg: &GateConfig,
    ) -> Result<LiveReference, PlantError> {
        let generator = calibration.target_generator().map_err(PlantError::Calibration)?;
        // The solver keeps its per-frame smoothness weight (not `set_frame_rate(50)`): the
        // rate-scaled, lighter weight made the warm-started solve take more iterations
        // (bench teleop p99 1.32 ms against 0.57 ms) for no measurable tracking gain.
        let ik = BodyIk::new(&robot, calibration, IkConfig::default()).map_err(PlantError::BodyIk)?;
        let hands = crate::reference::hand_retargeter(&robot, hands_cfg)?;
        let idle = StepReport { held: None, iterations: 0, accepted: 0, initial_cost: 0.0, final_cost: 0.0, close: [false; 5] };
        let root = robot.effector("root").ok_or_else(|| PlantError::RootEffector { profile: robot.profile_path.clone() })?;
        let site_in_root = (Vector3::from(robot.model.site_pos()[root.site_id]), {
            let s = robot.model.site_quat()[root.site_id];
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(s[0], s[1], s[2], s[3]))
        });
        let wrist = |name: &str| {
            calibration
                .effectors
                .iter()
                .position(|e| e.name == name)
                .ok_or_else(|| PlantError::CalibrationEffector { name: name.to_string() })
        };
        let wrist_targets = [wrist("left_wrist")?, wrist("right_wrist")?];
        let beta = crate::reference::mean_beta(hands.as_ref());
        let sites = PlantSites::new(&robot)?;
        let mut kinematics = ReferenceKinematics::new(&robot, &sites)?;
        let targets = generator.new_targets();
        let ne = ik.effector_count();
        let (nq, nv) = (robot.default_qpos.len(), robot.nv());
        let template = zero_frame();
        let q0 = robot.default_qpos.clone();
        let rest_geometry = {
            let t = generator.new_targets();
            let hand0 = vec![0.0; robot.hand_joints.len()];
            kinematics.frame(&q0, &hand0, [&t.effectors[wrist_targets[0]], &t.effectors[wrist_targets[1]]], &template, beta)
        };
        let ring = (0..HORIZON)
            .map(|_| LiveFrame {
                human: template.clone(),
                q_ref: q0.clone(),
                q_out: q0.clone(),
                qvel_ref: vec![0.0; nv],
                geometry: rest_geometry.0,
                thumb: rest_geometry.1,
                applied: 0.0,
            })
            .collect();
        debug_assert_eq!(q0.len(), nq);
        Ok(LiveReference {
            reports: vec![idle; hands.as_ref().map_or(0, |h| h.hands.len())],
            gate: ActionGate::new(gate_cfg),
            ring,
            before: q0.clone(),
            filled: false,
            prev: q0.clone(),
            q: q0,
            pos_err: vec![0.0; ne],
            ori_err: vec![0.0; ne],
            q_hand: vec![0.0; robot.hand_joints.len()],
            gate_now: GateMultipliers { manip: 0.5, loco: 0.5 },
            site_in_root,
            kinematics,
            wrist_targets,
            beta,
            ik_iterations: 0,
            first_hands: Vec::with_capacity(WINDOW),
            floor: FloorAlign::new(&robot, &RobotParts::default(), &AlignConfig::default()),
            robot,
            generator,
            ik,
            hands,
            targets,
        })
    }

    /// Scales the operator's positions for a subject `height` m tall (the calibration's
    /// own subject needs none): the same per-clip scaling the offline retargeting applies.
    pub fn set_subject_height(&mut self, height: f64) {
        self.generator = self.generator.for_subject(height);
    }

    /// The floor alignment with curation's settings other than the defaults
    /// (configs/curate.toml's `[robot]` and `[align]`), or None to turn it off.
    pub fn set_floor_alignment(&mut self, settings: Option<(&RobotParts, &AlignConfig)>) {
        self.floor = settings.and_then(|(parts, cfg)| FloorAlign::new(&self.robot, parts, cfg));
    }

    /// The root-height shift (m) the reference carries now (0 before any estimate).
    pub fn floor_shift(&self) -> f64 {
        self.floor.as_ref().map_or(0.0, |f| f.shift)
    }

    /// Starts over (a new operator session): the next tick solves from cold.
    pub fn reset(&mut self) {
        self.filled = false;
        if let Some(f) = &mut self.floor {
            f.estimator.reset();
            (f.shift, f.target, f.since_estimate) = (0.0, None, 0);
        }
        self.gate.reset();
        if let Some(h) = &mut self.hands {
            h.reset();
        }
    }

    pub fn robot(&self) -> &Arc<Robot> {
        &self.robot
    }

    /// Body-IK iterations of the last tick.
    pub fn ik_iterations(&self) -> usize {
        self.ik_iterations
    }

    /// Advances to the tick whose human window is `window` (25 frames at 50 Hz, index 15
    /// the current one).
    pub fn update(&mut self, window: &[HumanFrame]) {
        debug_assert_eq!(window.len(), WINDOW);
        let newest = PAST + HORIZON - 1;
        let continues = self.filled && continues_from(&window[newest - 1], &self.ring[HORIZON - 1].human);
        self.ik_iterations = 0;
        if continues {
            self.before.copy_from_slice(&self.ring[0].q_ref);
            self.ring.rotate_left(1);
            self.solve(HORIZON - 1, &window[newest], false);
            // The human frames themselves are this window's samples.
            for k in 0..HORIZON - 1 {
                self.ring[k].human.clone_from(&window[PAST + k]);
            }
            if let Some(f) = &mut self.floor {
                f.push(&self.ring[HORIZON - 1].q_ref);
                f.advance(false);
            }
        } else {
            if !self.filled {
                // β from the operator's measured hands, as the offline reference sizes it
                // from the clip's (median hand length; here over the first window).
                self.first_hands.clear();
                self.first_hands.extend(window.iter().map(|f| f.hands));
                if let Some(h) = &mut self.hands {
                    h.calibrate_to_subject(&self.first_hands);
                }
                self.beta = crate::reference::mean_beta(self.hands.as_ref());
            }
            for k in 0..HORIZON {
                self.solve(k, &window[PAST + k], k == 0);
            }
            self.before.copy_from_slice(&self.ring[0].q_ref);
            if let Some(f) = &mut self.floor {
                // A jump breaks the foot speeds across it; the shift found so far stays.
                f.estimator.reset();
                for slot in &self.ring {
                    f.push(&slot.q_ref);
                }
                f.advance(true);
            }
            self.filled = true;
        }
        let shift = self.floor_shift();
        for slot in &mut self.ring {
            shift_frame(slot, self.robot.root_qpos_adr + 2, shift);
        }
        // `q` and `prev` are free between solves: they carry the neighbours.
        for k in 0..HORIZON {
            self.prev.copy_from_slice(if k == 0 { &self.before } else { &self.ring[k - 1].q_ref });
            let steps = if k + 1 < HORIZON { 2.0 } else { 1.0 };
            self.q.copy_from_slice(&self.ring[(k + 1).min(HORIZON - 1)].q_ref);
            crate::reference::differentiate(
                &self.robot,
                &self.prev,
                &self.q,
                steps * crate::reward::CONTROL_DT,
                &mut self.ring[k].qvel_ref,
            );
        }
        if let Some(h) = &mut self.hands {
            h.step(&window[PAST].hands, &mut self.q_hand, &mut self.reports);
        }
        let g = self.gate.step(window);
        self.gate_now = g.multipliers();
    }

    /// Retargets `frame` into ring slot `k`: from cold (root placed at the calibrated root
    /// target), or warm-started from the previous solution.
    fn solve(&mut self, k: usize, frame: &HumanFrame, cold: bool) {
        self.generator.targets_into(frame, &mut self.targets);
        let stats = if cold {
            let r = &self.targets.root;
            let rot = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(r.quat[0], r.quat[1], r.quat[2], r.quat[3]))
                * self.site_in_root.1.inverse();
            let pos = Vector3::from(r.pos) - rot * self.site_in_root.0;
            let a = self.robot.root_qpos_adr;
            self.q.copy_from_slice(&self.robot.default_qpos);
            self.q[a..a + 3].copy_from_slice(pos.as_slice());
            self.q[a + 3..a + 7].copy_from_slice(&[rot.w, rot.i, rot.j, rot.k]);
            self.ik.solve_cold(&self.targets, &mut self.q, &mut self.pos_err, &mut self.ori_err)
        } else {
            self.prev.copy_from_slice(&self.ring[k.saturating_sub(1)].q_ref);
            self.q.copy_from_slice(&self.prev);
            self.ik.solve(&self.targets, &mut self.q, &self.prev, &mut self.pos_err, &mut self.ori_err)
        };
        self.ik_iterations += stats.iterations;
        let [l, r] = self.wrist_targets;
        let wrists = [&self.targets.effectors[l], &self.targets.effectors[r]];
        let (geometry, thumb) = self.kinematics.frame(&self.q, &self.q_hand, wrists, frame, self.beta);
        let slot = &mut self.ring[k];
        slot.human.clone_from(frame);
        slot.q_ref.copy_from_slice(&self.q);
        slot.q_out.copy_from_slice(&self.q);
        slot.geometry = geometry;
        slot.thumb = thumb;
        slot.applied = 0.0;
    }
}

impl ReferenceWindow for LiveReference {
    /// Future frames carry the current hand command and gate (only frame 0's are read).
    fn frame(&self, k: usize) -> ReferenceFrame<'_> {
        let f = &self.ring[k.min(HORIZON - 1)];
        ReferenceFrame {
            human: &f.human,
            q_ref: &f.q_out,
            qvel_ref: &f.qvel_ref,
            q_hand: &self.q_hand,
            gate: self.gate_now,
            geometry: &f.geometry,
            human_thumb_dist: &f.thumb,
        }
    }
}

/// Moves a ring frame's output posture and world-frame targets to root-height shift
/// `shift`, as curation's `shift_height` moves a clip's posture and targets.
fn shift_frame(slot: &mut LiveFrame, root_z: usize, shift: f64) {
    let d = shift - slot.applied;
    if d == 0.0 {
        return;
    }
    slot.q_out[root_z] += d;
    let g = &mut slot.geometry;
    g.root_pos[2] += d;
    for h in 0..2 {
        g.wrist_pos[h][2] += d;
        g.tip_targets[h].iter_mut().for_each(|p| p[2] += d);
    }
    g.ref_distal.iter_mut().for_each(|p| p[2] += d);
    slot.applied = shift;
}

/// Largest body-joint displacement (m) between the window's second-newest frame and the
/// ring's newest under which the window is taken to continue the ring. The buffer
/// resamples its frames at a steered playback clock, so consecutive windows agree to
/// well under a millimetre rather than bit for bit; a resync jumps much further.
const CONTINUITY_M: f64 = 0.05;

fn continues_from(a: &HumanFrame, b: &HumanFrame) -> bool {
    a.body_pos.iter().zip(&b.body_pos).all(|(p, q)| (0..3).all(|k| (p[k] - q[k]).abs() < CONTINUITY_M))
}

fn zero_frame() -> HumanFrame {
    use bodyhand_motion::canonical::HandFrame;
    HumanFrame {
        body_pos: [[0.0; 3]; 22],
        body_quat: [[1.0, 0.0, 0.0, 0.0]; 22],
        hands: [HandFrame { keypoints: [[0.0; 3]; 21], wrist_quat: [1.0, 0.0, 0.0, 0.0] }; 2],
    }
}
