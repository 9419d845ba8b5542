//! Calibrated targets per human frame (the body IK's goals).

use crate::error::UnknownCanonicalJoint;
use crate::rotation::{mat_to_quat, quat_to_mat};
use crate::solve::Calibration;
use bodyhand_motion::canonical::{body_joint_index, HumanFrame};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EffectorTarget {
    pub pos: [f64; 3],
    pub quat: [f64; 4],
}

/// Targets for one frame: the root first, then the calibrated effectors in
/// `Calibration::effectors` order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibratedTargets {
    pub root: EffectorTarget,
    pub effectors: Vec<EffectorTarget>,
}

#[derive(Debug, Clone)]
struct Prepared {
    human_joint: usize,
    scale: Vector3<f64>,
    offset: Vector3<f64>,
    r_off: Matrix3<f64>,
    ground_contact: bool,
}

/// A calibration resolved against the canonical joint table, ready for per-frame use.
#[derive(Debug, Clone)]
pub struct TargetGenerator {
    root_joint: usize,
    height_ratio: f64,
    horizontal_scale: f64,
    root_off: Matrix3<f64>,
    effectors: Vec<Prepared>,
    /// Height of the subject the calibration was fitted for (m).
    calibration_subject_height: f64,
    /// Factor applied to human positions: calibration subject height / clip subject height.
    subject_scale: f64,
}

impl Calibration {
    pub fn target_generator(&self) -> Result<TargetGenerator, UnknownCanonicalJoint> {
        let idx = |n: &str| body_joint_index(n).ok_or_else(|| UnknownCanonicalJoint(n.to_string()));
        Ok(TargetGenerator {
            root_joint: idx("pelvis")?,
            height_ratio: self.root.height_ratio,
            horizontal_scale: self.root.horizontal_scale,
            root_off: quat_to_mat(self.root.orientation_offset),
            effectors: self
                .effectors
                .iter()
                .map(|e| {
                    Ok(Prepared {
                        human_joint: idx(&e.human_joint)?,
                        scale: e.scale.into(),
                        offset: e.offset.into(),
                        r_off: quat_to_mat(e.orientation_offset),
                        ground_contact: e.ground_contact,
                    })
                })
                .collect::<Result<_, UnknownCanonicalJoint>>()?,
            calibration_subject_height: self.subject_height,
            subject_scale: 1.0,
        })
    }
}

impl TargetGenerator {
    pub fn effector_count(&self) -> usize {
        self.effectors.len()
    }

    /// This generator for clips of a subject `subject_height` m tall: human positions
    /// are scaled by calibration subject height / `subject_height` before the
    /// calibration applies (orientations are unchanged). An unknown (non-positive or
    /// non-finite) height on either side leaves positions as they are.
    pub fn for_subject(&self, subject_height: f64) -> TargetGenerator {
        let (hc, h) = (self.calibration_subject_height, subject_height);
        let subject_scale = if hc.is_finite() && hc > 0.0 && h.is_finite() && h > 0.0 { hc / h } else { 1.0 };
        TargetGenerator { subject_scale, ..self.clone() }
    }

    /// The factor applied to human positions (1 for the calibration's own subject).
    pub fn subject_scale(&self) -> f64 {
        self.subject_scale
    }

    /// Writes the targets of `frame` into `out` (sized by [`Self::new_targets`]).
    pub fn targets_into(&self, frame: &HumanFrame, out: &mut CalibratedTargets) {
        let k = self.subject_scale;
        let hr = k * Vector3::from(frame.body_pos[self.root_joint]);
        let rr = quat_to_mat(frame.body_quat[self.root_joint]);
        let b = Vector3::new(self.horizontal_scale * hr.x, self.horizontal_scale * hr.y, self.height_ratio * hr.z);
        out.root = EffectorTarget { pos: b.into(), quat: mat_to_quat(&(rr * self.root_off)) };
        for (p, o) in self.effectors.iter().zip(out.effectors.iter_mut()) {
            let hj = k * Vector3::from(frame.body_pos[p.human_joint]);
            let rel = hj - hr;
            let rj = quat_to_mat(frame.body_quat[p.human_joint]) * p.r_off;
            let scaled = if p.ground_contact {
                // anchored to the world horizontally, consistently with the root target
                Vector3::new(self.horizontal_scale * hj.x, self.horizontal_scale * hj.y, b.z + p.scale.z * rel.z)
            } else {
                b + rr * (rr.transpose() * rel).component_mul(&p.scale)
            };
            let pos = scaled + rj * p.offset;
            *o = EffectorTarget { pos: pos.into(), quat: mat_to_quat(&rj) };
        }
    }

    pub fn new_targets(&self) -> CalibratedTargets {
        let z = EffectorTarget { pos: [0.0; 3], quat: [1.0, 0.0, 0.0, 0.0] };
        CalibratedTargets { root: z, effectors: vec![z; self.effectors.len()] }
    }

    pub fn targets(&self, frame: &HumanFrame) -> CalibratedTargets {
        let mut t = self.new_targets();
        self.targets_into(frame, &mut t);
        t
    }
}
