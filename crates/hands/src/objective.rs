//! The DexPilot cost of one hand and its derivatives, computed together:
//!
//!   C(q) = ½ Σ_i w_i ‖r_i(q) − t_i‖² + γ‖q − q_prev‖² + ρ‖q − q_rest‖²
//!
//! r_i(q) is the i-th robot keypoint vector (wrist→tip or tip→tip) in the palm frame,
//! t_i = f(d_i)·r̂_i its target (set per frame by the retargeter), w_i = s(d_i) its
//! weight. [`Objective::evaluate`] returns C and, on request, ∇C and the Gauss–Newton
//! matrix Σ w_i J_iᵀJ_i + 2(γ + ρ)I from the same forward-kinematics pass, so value
//! and gradient cannot disagree.

use crate::kinematics::{HandFk, HandKinematics, MAX_CHAIN_JOINTS, MAX_HAND_DOF};

/// Most keypoint vectors per hand.
pub const MAX_VECTORS: usize = 24;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum VectorKind {
    /// Wrist → fingertip.
    PalmToTip,
    /// S1: thumb tip → finger tip.
    ThumbToFinger,
    /// S2: finger tip → finger tip (non-thumb).
    FingerToFinger,
}

/// r = tip[to] − (tip[from] or the wrist when `from` is `None`); fingers thumb first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VectorSpec {
    pub kind: VectorKind,
    pub from: Option<usize>,
    pub to: usize,
}

/// Gradient and Gauss–Newton matrix buffers.
pub type Gradient = [f64; MAX_HAND_DOF];
pub type GaussNewton = [[f64; MAX_HAND_DOF]; MAX_HAND_DOF];

#[derive(Debug, Clone)]
pub struct Objective {
    pub specs: [VectorSpec; MAX_VECTORS],
    pub nvec: usize,
    pub targets: [[f64; 3]; MAX_VECTORS],
    pub weights: [f64; MAX_VECTORS],
    pub q_prev: [f64; MAX_HAND_DOF],
    pub q_rest: [f64; MAX_HAND_DOF],
    pub gamma: f64,
    pub rest_weight: f64,
}

impl Objective {
    pub fn new(specs: &[VectorSpec], gamma: f64, rest_weight: f64) -> Objective {
        assert!(specs.len() <= MAX_VECTORS, "at most {MAX_VECTORS} vectors");
        let mut s = [VectorSpec { kind: VectorKind::PalmToTip, from: None, to: 0 }; MAX_VECTORS];
        s[..specs.len()].copy_from_slice(specs);
        Objective {
            specs: s,
            nvec: specs.len(),
            targets: [[0.0; 3]; MAX_VECTORS],
            weights: [0.0; MAX_VECTORS],
            q_prev: [0.0; MAX_HAND_DOF],
            q_rest: [0.0; MAX_HAND_DOF],
            gamma,
            rest_weight,
        }
    }

    /// The robot vector of `spec` from a forward-kinematics result.
    pub fn robot_vector(kin: &HandKinematics, fk: &HandFk, spec: &VectorSpec) -> [f64; 3] {
        let base = match spec.from {
            Some(f) => fk.fingers[f].tip,
            None => kin.wrist(),
        };
        let t = fk.fingers[spec.to].tip;
        [t[0] - base[0], t[1] - base[1], t[2] - base[2]]
    }

    /// C(q); with `derivs`, also writes ∇C and the Gauss–Newton matrix (first
    /// `kin.ndof()` entries / rows and columns).
    pub fn evaluate(&self, kin: &HandKinematics, q: &[f64], fk: &mut HandFk, derivs: Option<(&mut Gradient, &mut GaussNewton)>) -> f64 {
        let n = kin.ndof();
        let want = derivs.is_some();
        kin.forward(q, fk, want);
        let mut cost = 0.0;
        let mut reg = 0.0;
        for k in 0..n {
            let dp = q[k] - self.q_prev[k];
            let dr = q[k] - self.q_rest[k];
            reg += self.gamma * dp * dp + self.rest_weight * dr * dr;
        }
        let Some((grad, gn)) = derivs else {
            for i in 0..self.nvec {
                let r = Self::robot_vector(kin, fk, &self.specs[i]);
                let t = self.targets[i];
                let e = [r[0] - t[0], r[1] - t[1], r[2] - t[2]];
                cost += 0.5 * self.weights[i] * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
            }
            return cost + reg;
        };
        for k in 0..n {
            grad[k] = 2.0 * (self.gamma * (q[k] - self.q_prev[k]) + self.rest_weight * (q[k] - self.q_rest[k]));
            gn[k][..n].fill(0.0);
            gn[k][k] = 2.0 * (self.gamma + self.rest_weight);
        }
        // Per vector, the Jacobian's nonzero columns: +∂tip[to], −∂tip[from].
        let mut cols = [0usize; 2 * MAX_CHAIN_JOINTS];
        let mut jac = [[0.0f64; 3]; 2 * MAX_CHAIN_JOINTS];
        for i in 0..self.nvec {
            let spec = self.specs[i];
            let w = self.weights[i];
            let r = Self::robot_vector(kin, fk, &spec);
            let t = self.targets[i];
            let e = [r[0] - t[0], r[1] - t[1], r[2] - t[2]];
            cost += 0.5 * w * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
            let mut m = 0;
            let mut push = |dofs: &[usize], columns: &[[f64; 3]], sign: f64, m: &mut usize| {
                for (&d, c) in dofs.iter().zip(columns) {
                    let slot = match cols[..*m].iter().position(|&x| x == d) {
                        Some(s) => s,
                        None => {
                            cols[*m] = d;
                            jac[*m] = [0.0; 3];
                            *m += 1;
                            *m - 1
                        }
                    };
                    for a in 0..3 {
                        jac[slot][a] += sign * c[a];
                    }
                }
            };
            let to_dofs = kin.chain_dofs(spec.to);
            push(to_dofs, &fk.fingers[spec.to].jac[..to_dofs.len()], 1.0, &mut m);
            if let Some(f) = spec.from {
                let from_dofs = kin.chain_dofs(f);
                push(from_dofs, &fk.fingers[f].jac[..from_dofs.len()], -1.0, &mut m);
            }
            for a in 0..m {
                let ja = jac[a];
                grad[cols[a]] += w * (ja[0] * e[0] + ja[1] * e[1] + ja[2] * e[2]);
                for b in a..m {
                    let jb = jac[b];
                    let h = w * (ja[0] * jb[0] + ja[1] * jb[1] + ja[2] * jb[2]);
                    gn[cols[a]][cols[b]] += h;
                    if a != b {
                        gn[cols[b]][cols[a]] += h;
                    }
                }
            }
        }
        cost + reg
    }
}
