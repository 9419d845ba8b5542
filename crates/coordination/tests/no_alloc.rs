//! The per-step hot path allocates nothing: a counting global allocator watches
//! `ActionGate::step` and `reward_gates` after construction.

mod common;

use bodyhand_coordination::{reward_gates, ActionGate, GateConfig, WINDOW};
use bodyhand_motion::synth::Regime;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::SeqCst);
        System.realloc(p, l, n)
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn gate_steps_allocate_nothing() {
    let cfg = GateConfig::default();
    let clip = common::clip50(Regime::GateTransition, 12.0, 0);
    let mut gate = ActionGate::new(&cfg);
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut acc = 0.0;
    for t in 0..clip.frames.len() - WINDOW {
        let o = gate.step(&clip.frames[t..t + WINDOW]);
        let r = reward_gates(&cfg.reward_gates, &clip.frames[t]);
        acc += o.m_manip + o.m_loco + r.interhand_tips;
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(acc > 0.0);
    assert_eq!(after - before, 0, "allocations during {} steps", clip.frames.len() - WINDOW);
}
