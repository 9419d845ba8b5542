//! The merge of generator commands and residual corrections (design.md §10.1):
//!
//! ã^B = a^B + α · m^B ⊙ s^R_B ⊙ tanh(u^B),   q̃^H = q^H + α · m^M s^R_H ⊙ tanh(u^H)
//!
//! m^B hands m^L to the channels that follow the locomotion gate (legs) and m^M to the
//! rest; α ∈ [0, 1] is the runtime's residual authority (1 in training and evaluation,
//! faded to 0 by the teleop link monitor). A channel whose applied scale is exactly zero
//! passes the generator command through untouched, so all bounds 0 reproduces direct
//! composition bit for bit on the very same code path (no separate "residual off" branch).

/// Which action-gate multiplier a channel follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GateChannel {
    Locomotion,
    Manipulation,
}

/// The two action-gate multipliers of one control tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateMultipliers {
    pub manip: f64,
    pub loco: f64,
}

impl GateMultipliers {
    pub fn of(&self, ch: GateChannel) -> f64 {
        match ch {
            GateChannel::Locomotion => self.loco,
            GateChannel::Manipulation => self.manip,
        }
    }
}

/// Per-channel residual bounds s^R and gate assignment for the body and hand commands.
#[derive(Debug, Clone, PartialEq)]
pub struct MergeLayout {
    pub body_bound: Vec<f64>,
    pub body_gate: Vec<GateChannel>,
    pub hand_bound: Vec<f64>,
}

impl MergeLayout {
    /// The same layout with every bound zero: direct composition.
    pub fn zeroed(&self) -> MergeLayout {
        MergeLayout {
            body_bound: vec![0.0; self.body_bound.len()],
            body_gate: self.body_gate.clone(),
            hand_bound: vec![0.0; self.hand_bound.len()],
        }
    }

    /// Channels with a nonzero bound (the raw-saturation denominator).
    pub fn active_channels(&self) -> usize {
        self.body_bound.iter().chain(&self.hand_bound).filter(|b| **b != 0.0).count()
    }
}

/// Merges one tick's commands into `out_body` (normalized body action) and `out_hand`
/// (hand joint targets, rad). `u_body`/`u_hand` are the raw (pre-tanh) residual heads.
#[allow(clippy::too_many_arguments)]
pub fn merge_commands(
    layout: &MergeLayout,
    gate: GateMultipliers,
    authority: f64,
    a_body: &[f64],
    q_hand: &[f64],
    u_body: &[f64],
    u_hand: &[f64],
    out_body: &mut [f64],
    out_hand: &mut [f64],
) {
    debug_assert_eq!(a_body.len(), layout.body_bound.len());
    debug_assert_eq!(q_hand.len(), layout.hand_bound.len());
    for i in 0..a_body.len() {
        let scale = authority * gate.of(layout.body_gate[i]) * layout.body_bound[i];
        out_body[i] = if scale == 0.0 { a_body[i] } else { a_body[i] + scale * u_body[i].tanh() };
    }
    let hand_gate = authority * gate.manip;
    for i in 0..q_hand.len() {
        let scale = hand_gate * layout.hand_bound[i];
        out_hand[i] = if scale == 0.0 { q_hand[i] } else { q_hand[i] + scale * u_hand[i].tanh() };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> MergeLayout {
        MergeLayout {
            body_bound: vec![0.1, 0.25, 0.0],
            body_gate: vec![GateChannel::Locomotion, GateChannel::Manipulation, GateChannel::Manipulation],
            hand_bound: vec![0.15, 0.15],
        }
    }

    #[test]
    fn zero_bounds_pass_generators_through_bit_for_bit() {
        let l = layout().zeroed();
        let a = [0.3, -0.0, 1e-300];
        let q = [-0.7, 0.2];
        let (mut ob, mut oh) = ([9.0; 3], [9.0; 2]);
        // Even non-finite heads cannot leak through a zero scale.
        merge_commands(
            &l,
            GateMultipliers { manip: 1.0, loco: 1.0 },
            1.0,
            &a,
            &q,
            &[f64::NAN, 5.0, 1e9],
            &[f64::INFINITY, -3.0],
            &mut ob,
            &mut oh,
        );
        for (x, y) in ob.iter().zip(&a) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
        for (x, y) in oh.iter().zip(&q) {
            assert_eq!(x.to_bits(), y.to_bits());
        }
    }

    #[test]
    fn gates_route_to_their_channels() {
        let l = layout();
        let g = GateMultipliers { manip: 0.8, loco: 0.6 };
        let (mut ob, mut oh) = ([0.0; 3], [0.0; 2]);
        merge_commands(&l, g, 0.5, &[0.0; 3], &[0.0; 2], &[1.0, 1.0, 1.0], &[-1.0, 0.0], &mut ob, &mut oh);
        let t = 1f64.tanh();
        assert!((ob[0] - 0.5 * 0.6 * 0.1 * t).abs() < 1e-15);
        assert!((ob[1] - 0.5 * 0.8 * 0.25 * t).abs() < 1e-15);
        assert_eq!(ob[2], 0.0);
        assert!((oh[0] + 0.5 * 0.8 * 0.15 * t).abs() < 1e-15);
        assert_eq!(l.active_channels(), 4);
    }
}
