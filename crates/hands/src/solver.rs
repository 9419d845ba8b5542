//! Bound-constrained Levenberg–Marquardt for the hand objective.
//!
//! Each iteration fixes the joints that sit on a bound with the gradient pushing them
//! outward, solves the damped Gauss–Newton system (H_FF + λ·diag H_FF) δ = −∇C_F on the
//! free joints (Cholesky), projects q + δ onto the joint box and keeps the step only if
//! the cost drops, so the cost never increases within a solve. Rejected steps raise λ
//! (toward a scaled projected-gradient step, which is a descent direction), accepted
//! ones lower it. Everything lives on the stack; a solve allocates nothing.

use crate::kinematics::{HandFk, HandKinematics, MAX_HAND_DOF};
use crate::objective::{GaussNewton, Gradient, Objective};

/// Most iterations a solve may be configured to run.
pub const MAX_ITERATIONS: usize = 64;

#[derive(Debug, Clone, Copy)]
pub struct SolverSettings {
    pub max_iterations: usize,
    pub relative_tolerance: f64,
    pub initial_damping: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct SolveStats {
    /// Iterations run (accepted plus rejected steps).
    pub iterations: usize,
    /// Accepted steps.
    pub accepted: usize,
    /// Cost at the start and after each accepted step: `costs[..accepted + 1]`.
    pub costs: [f64; MAX_ITERATIONS + 1],
}

impl SolveStats {
    pub fn initial_cost(&self) -> f64 {
        self.costs[0]
    }
    pub fn final_cost(&self) -> f64 {
        self.costs[self.accepted]
    }
    pub fn cost_trace(&self) -> &[f64] {
        &self.costs[..self.accepted + 1]
    }
}

/// Cholesky solve of the `m`×`m` system in `a` (overwritten) for `b` (overwritten with
/// the solution). Returns false when `a` is not positive definite.
fn cholesky_solve(a: &mut GaussNewton, b: &mut Gradient, m: usize) -> bool {
    for j in 0..m {
        let mut d = a[j][j];
        for k in 0..j {
            d -= a[j][k] * a[j][k];
        }
        if d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j][j] = d;
        for i in j + 1..m {
            let mut s = a[i][j];
            for k in 0..j {
                s -= a[i][k] * a[j][k];
            }
            a[i][j] = s / d;
        }
    }
    for i in 0..m {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i][k] * b[k];
        }
        b[i] = s / a[i][i];
    }
    for i in (0..m).rev() {
        let mut s = b[i];
        for k in i + 1..m {
            s -= a[k][i] * b[k];
        }
        b[i] = s / a[i][i];
    }
    true
}

/// Minimizes `obj` over the box [lower, upper], starting from `q` (clamped into the box
/// first) and leaving the result in `q`. `fk` is scratch space (it ends holding the
/// last trial point, not necessarily the result).
pub fn solve_bounded(obj: &Objective, kin: &HandKinematics, q: &mut [f64], settings: &SolverSettings, fk: &mut HandFk) -> SolveStats {
    let n = kin.ndof();
    let (lower, upper) = (kin.lower(), kin.upper());
    for k in 0..n {
        q[k] = q[k].clamp(lower[k], upper[k]);
    }
    // Two derivative buffers: the current point's and the trial's, swapped by index.
    let mut grads: [Gradient; 2] = [[0.0; MAX_HAND_DOF]; 2];
    let mut gns: [GaussNewton; 2] = [[[0.0; MAX_HAND_DOF]; MAX_HAND_DOF]; 2];
    let mut cur = 0;
    let mut cost = {
        let (g, h) = (&mut grads[cur], &mut gns[cur]);
        obj.evaluate(kin, q, fk, Some((g, h)))
    };
    let mut stats = SolveStats { iterations: 0, accepted: 0, costs: [0.0; MAX_ITERATIONS + 1] };
    stats.costs[0] = cost;
    let mut lambda = settings.initial_damping;
    let max_it = settings.max_iterations.min(MAX_ITERATIONS);
    let mut free = [0usize; MAX_HAND_DOF];
    let mut a: GaussNewton = [[0.0; MAX_HAND_DOF]; MAX_HAND_DOF];
    let mut step: Gradient = [0.0; MAX_HAND_DOF];
    let mut trial = [0.0; MAX_HAND_DOF];
    while stats.iterations < max_it {
        stats.iterations += 1;
        let (grad, gn) = (&grads[cur], &gns[cur]);
        let mut m = 0;
        let mut pg = 0.0;
        for k in 0..n {
            let at_low = q[k] <= lower[k] && grad[k] > 0.0;
            let at_high = q[k] >= upper[k] && grad[k] < 0.0;
            if !(at_low || at_high) {
                free[m] = k;
                pg += grad[k] * grad[k];
                m += 1;
            }
        }
        if m == 0 || pg.sqrt() < 1e-14 {
            break;
        }
        for i in 0..m {
            for j in 0..m {
                a[i][j] = gn[free[i]][free[j]];
            }
            a[i][i] += lambda * gn[free[i]][free[i]].max(1e-9);
            step[i] = -grad[free[i]];
        }
        if !cholesky_solve(&mut a, &mut step, m) {
            lambda *= 10.0;
            continue;
        }
        trial[..n].copy_from_slice(&q[..n]);
        let mut moved = 0.0f64;
        for i in 0..m {
            let k = free[i];
            trial[k] = (q[k] + step[i]).clamp(lower[k], upper[k]);
            moved = moved.max((trial[k] - q[k]).abs());
        }
        if moved < 1e-12 {
            break;
        }
        let other = 1 - cur;
        let cost_t = {
            let (g, h) = (&mut grads[other], &mut gns[other]);
            obj.evaluate(kin, &trial[..n], fk, Some((g, h)))
        };
        if cost_t < cost {
            let gain = (cost - cost_t) / cost.max(1e-300);
            q[..n].copy_from_slice(&trial[..n]);
            cost = cost_t;
            cur = other;
            stats.accepted += 1;
            stats.costs[stats.accepted] = cost;
            lambda = (lambda * 0.3).max(1e-9);
            if gain < settings.relative_tolerance {
                break;
            }
        } else {
            lambda *= 8.0;
            if lambda > 1e10 {
                break;
            }
        }
    }
    stats
}
