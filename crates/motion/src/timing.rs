//! The control grid every stage after retargeting works on (design.md §2.3, §10.2):
//! 50 Hz ticks, and the 25-frame human-reference window (15 past frames, the current
//! one, 9 future) the action gate reads and the live buffer supplies. Defined here, the
//! crate every later stage depends on, so no stage keeps its own copy.

/// Control rate (Hz).
pub const CONTROL_HZ: f64 = 50.0;
/// Control period (s).
pub const CONTROL_DT: f64 = 1.0 / CONTROL_HZ;
/// Past frames in a reference window, before the current one.
pub const WINDOW_PAST: usize = 15;
/// Future frames in a reference window, after the current one (180 ms at 50 Hz).
pub const WINDOW_FUTURE: usize = 9;
/// Frames in a reference window.
pub const WINDOW_LEN: usize = WINDOW_PAST + 1 + WINDOW_FUTURE;

#[cfg(test)]
mod tests {
    #[test]
    fn period_is_the_literal_the_stages_used() {
        assert_eq!(super::CONTROL_DT.to_bits(), 0.02f64.to_bits());
        assert_eq!(super::WINDOW_LEN, 25);
    }
}
