//! Retargeting the motion synthesizer's manipulation and close-bimanual clips, the
//! pinch-heavy regimes (design.md §3.3), through the same metrics `bodyhand hands` reports.

use crate::common;

use bodyhand_hands::*;
use bodyhand_motion::canonical::HandFrame;
use bodyhand_motion::synth::{synthesize_clip, Regime};

fn score(frames: &[[HandFrame; 2]]) -> (ClipMetrics, usize) {
    let robot = common::robot();
    let mut bi = BimanualRetargeter::new(&robot, &common::config()).unwrap();
    bi.calibrate_to_subject(frames);
    let mut out = vec![0.0; bi.ndof()];
    let idle = StepReport { held: None, iterations: 0, accepted: 0, initial_cost: 0.0, final_cost: 0.0, close: [false; 5] };
    let mut reports = vec![idle; 2];
    let mut acc = MetricsAccumulator::default();
    let mut held = 0;
    for pair in frames {
        bi.step(pair, &mut out, &mut reports);
        assert!(out.iter().all(|v| v.is_finite()));
        for (i, r) in bi.hands.iter().enumerate() {
            held += reports[i].held.is_some() as usize;
            let h = bi.human_hand_of(i);
            acc.add(r.kinematics(), h == 1, &pair[h], r.output());
        }
    }
    (acc.finish(), held)
}

#[test]
fn synthesized_manipulation_and_close_bimanual_clips() {
    let mut pinch_frames = 0;
    for regime in [Regime::Manipulation, Regime::CloseBimanual] {
        for seed in [1u64, 2, 3] {
            let clip = synthesize_clip(regime, regime.min_seconds().max(20.0), seed).unwrap();
            let frames: Vec<[HandFrame; 2]> = clip.canonical_frames().iter().map(|f| f.hands).collect();
            let (m, held) = score(&frames);
            eprintln!("{regime} seed {seed}: {m:?}");
            assert_eq!(held, 0, "{regime} seed {seed}: synthesized hands are always valid");
            assert!(m.thumb_tip_err_cm < 1.0, "{regime} seed {seed}: {m:?}");
            if let Some(p) = m.pinch_success {
                assert!(p >= 0.95, "{regime} seed {seed}: {m:?}");
            }
            pinch_frames += m.pinch_frames;
        }
    }
    assert!(pinch_frames > 0, "the manipulation regimes contain pinches");
}

#[test]
fn synthesized_bvh_goes_through_the_soma_rig_loader() {
    use bodyhand_motion::bvh::Bvh;
    use bodyhand_motion::rig::{to_canonical, RigMapping};
    let clip = synthesize_clip(Regime::Manipulation, Regime::Manipulation.min_seconds().max(20.0), 4).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("manipulation.bvh");
    std::fs::write(&path, clip.to_bvh().unwrap().to_bvh_string()).unwrap();
    let mapping = RigMapping::load(&std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/rigs/soma.toml")).unwrap();
    let canonical = to_canonical(&Bvh::load(&path).unwrap(), &mapping, "manipulation.bvh").unwrap();
    assert!(!canonical.flags.no_fingers_in_source);
    let frames: Vec<[HandFrame; 2]> = canonical.frames.iter().map(|f| f.hands).collect();
    let (m, held) = score(&frames);
    eprintln!("manipulation via BVH: {m:?}");
    assert_eq!(held, 0);
    assert!(m.thumb_tip_err_cm < 1.0, "{m:?}");
    if let Some(p) = m.pinch_success {
        assert!(p >= 0.95, "{m:?}");
    }
}
