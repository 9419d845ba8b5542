//! Real mocap arrives at 30, 60, 100 and 120 Hz: the same motion, with the same defects,
//! must get the same verdicts from every stage at each rate (the thresholds are stated
//! per second or at a reference rate and scale with the frame rate).

use crate::common;

use bodyhand_curate::{CurateConfig, Curator, Verdict};
use bodyhand_retarget::RetargetedClip;
use common::{adr, clean_clip, refresh, robot};

/// (stage, verdict, reason) of every decision.
fn verdicts(cur: &Curator, clip: RetargetedClip) -> Vec<(String, Verdict, String)> {
    let mut replay = cur.replay();
    let (ds, _) = cur.curate(&mut replay, clip).expect("valid clip");
    ds.into_iter().map(|d| (d.stage.to_string(), d.verdict, d.reason.to_string())).collect()
}

/// The clean clip at `fps` with one defect, all defined in seconds.
fn with_defect(robot: &bodyhand_robot::Robot, fps: f64, defect: &str) -> RetargetedClip {
    let mut clip = clean_clip(robot, defect, fps, 3.0);
    // A 0.1 s branch flip starting at 1.25 s: 12 frames at 120 Hz, 3 at 30 Hz.
    let window: Vec<usize> = (0..clip.frames()).filter(|&f| (1.25..1.35 - 1e-9).contains(&(f as f64 / fps))).collect();
    match defect {
        "clean" => {}
        "flip-one-joint" | "flip-four-joints" => {
            let joints: &[&str] = if defect == "flip-one-joint" {
                &["l_elbow"]
            } else {
                &["l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow"]
            };
            for j in joints {
                let a = adr(robot, j);
                for &f in &window {
                    clip.qpos[f][a] += 30f64.to_radians();
                }
            }
            refresh(robot, &mut clip);
        }
        "foot-sliding" => {
            let x = robot.root_qpos_adr;
            for (f, q) in clip.qpos.iter_mut().enumerate() {
                q[x] += 0.08 * (2.0 * std::f64::consts::PI * 2.0 * f as f64 / fps).sin();
            }
            refresh(robot, &mut clip);
        }
        _ => unreachable!(),
    }
    clip
}

#[test]
fn thirty_sixty_and_hundred_hz_clips_get_the_verdicts_of_the_120_hz_clip() {
    let robot = robot();
    let cur = Curator::new(&robot, CurateConfig::default()).unwrap();
    for defect in ["clean", "flip-one-joint", "flip-four-joints", "foot-sliding"] {
        let reference = verdicts(&cur, with_defect(&robot, 120.0, defect));
        match defect {
            "clean" => assert!(reference.iter().all(|v| v.1 != Verdict::Rejected), "{reference:?}"),
            "foot-sliding" => assert!(reference.iter().any(|v| v.1 == Verdict::Rejected && v.2 == "foot_sliding"), "{reference:?}"),
            "flip-four-joints" => assert!(reference.iter().any(|v| v.1 == Verdict::Rejected), "{reference:?}"),
            _ => assert!(reference.iter().any(|v| v.1 != Verdict::Kept), "a one-joint flip is noticed at 120 Hz: {reference:?}"),
        }
        for fps in [100.0, 60.0, 30.0] {
            let got = verdicts(&cur, with_defect(&robot, fps, defect));
            assert_eq!(got, reference, "{defect} at {fps} Hz");
        }
    }
}
