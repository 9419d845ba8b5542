//! The plant half of the frame-rate check (the curation half is
//! crates/curate/tests/integration/frame_rates.rs): the same motion delivered at 30, 60
//! and 100 Hz instead of 120 Hz must give, after retargeting, the 50 Hz plant reference
//! the 120 Hz delivery gives, within what the coarser sampling itself loses.
//!
//! Stated tolerances, at every rate: body joint references within 0.05 rad (95% of
//! frames within 0.03 rad: the 50 Hz joints are interpolated between coarser IK
//! solutions), root within 1 mm, the resampled human wrists within 1 mm, action gates
//! within 0.005. The calibrated wrist targets are taken from the source frame nearest
//! each control time (`PlantReference::build`), so they may differ by the distance a
//! wrist moves in half a source frame, plus 2 mm.

use bodyhand_calibrate::{calibrate, Mode, PairSet};
use bodyhand_motion::synth::{synthesize_clip, Regime};
use bodyhand_plant::{load_setup, PlantReference};
use bodyhand_retarget::{IkConfig, Retargeter};
use std::path::Path;

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// 95th percentile and maximum.
fn p95_max(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[((v.len() - 1) as f64 * 0.95).round() as usize], *v.last().unwrap())
}

#[test]
fn plant_references_from_30_60_100_hz_agree_with_the_120_hz_one() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let setup = load_setup(
        &root.join("assets/robots/ao29/ao29.toml"),
        Some(&root.join("configs/plant.toml")),
        Some(&root.join("configs/gate.toml")),
    )
    .unwrap();
    let robot = &setup.model.robot;
    let pairs_path = root.join("assets/calibration/ao29_pairs.json");
    let cal = calibrate(robot, &PairSet::load(&pairs_path).unwrap(), Mode::Triaxial, &pairs_path).unwrap();
    let rt = Retargeter::new(robot, &cal, IkConfig::default()).unwrap();
    let mut ik = rt.solver();
    let synth = synthesize_clip(Regime::Manipulation, 6.0, 3).unwrap();
    let mapping = bodyhand_motion::rig::RigMapping::load(&root.join("assets/rigs/soma.toml")).unwrap();
    let human120 = bodyhand_motion::rig::to_canonical(&synth.to_bvh().unwrap(), &mapping, "synth").unwrap();
    let build = |human: &bodyhand_motion::canonical::HumanClip, ik: &mut bodyhand_retarget::BodyIk| {
        let clip = rt.retarget(ik, human);
        PlantReference::build(robot, &setup.model.sites, setup.hands_cfg.as_ref(), &setup.gate_cfg, &clip).unwrap()
    };
    let reference = build(&human120, &mut ik);
    let joints: Vec<usize> = robot.body_joints.iter().map(|j| j.qpos_adr).collect();
    // Fastest calibrated wrist target of the 120 Hz reference (m/s).
    let wrist_speed = (1..reference.frames())
        .flat_map(|k| (0..2).map(move |s| (k, s)))
        .map(|(k, s)| dist(reference.geometry[k].wrist_pos[s], reference.geometry[k - 1].wrist_pos[s]) * 50.0)
        .fold(0.0, f64::max);
    for fps in [100.0, 60.0, 30.0] {
        let human = bodyhand_motion::ops::resample(&human120, fps).unwrap();
        let r = build(&human, &mut ik);
        // The last 50 Hz frame can drop where the shorter clip ends a sample early.
        let t = reference.frames().min(r.frames());
        assert!(t + 1 >= reference.frames(), "{fps} Hz: {} frames against {}", r.frames(), reference.frames());
        let (mut joint, mut root_pos, mut wrist, mut human_wrist, mut gate) = (vec![], vec![], vec![], vec![], vec![]);
        for k in 0..t {
            let (a, b) = (&reference, &r);
            joint.push(joints.iter().map(|&i| (a.q_ref[k][i] - b.q_ref[k][i]).abs()).fold(0.0, f64::max));
            root_pos.push(dist(a.geometry[k].root_pos, b.geometry[k].root_pos));
            wrist.push((0..2).map(|s| dist(a.geometry[k].wrist_pos[s], b.geometry[k].wrist_pos[s])).fold(0.0, f64::max));
            human_wrist.push((20..22).map(|j| dist(a.human[k].body_pos[j], b.human[k].body_pos[j])).fold(0.0, f64::max));
            gate.push((a.gate[k].manip - b.gate[k].manip).abs().max((a.gate[k].loco - b.gate[k].loco).abs()));
        }
        let (j95, jmax) = p95_max(joint);
        let (r95, rmax) = p95_max(root_pos);
        let (w95, wmax) = p95_max(wrist);
        let (h95, hmax) = p95_max(human_wrist);
        let (g95, gmax) = p95_max(gate);
        eprintln!(
            "{fps} Hz vs 120 Hz (wrists up to {wrist_speed:.2} m/s) over {t} frames (p95 / max): body joints {j95:.4} / {jmax:.4} rad, root {:.2} / {:.2} mm, wrist targets {:.2} / {:.2} mm, human wrists {:.2} / {:.2} mm, gates {g95:.4} / {gmax:.4}",
            r95 * 1e3,
            rmax * 1e3,
            w95 * 1e3,
            wmax * 1e3,
            h95 * 1e3,
            hmax * 1e3
        );
        let wrist_tol = wrist_speed * 0.5 / fps + 0.002;
        assert!(jmax <= 0.05 && j95 <= 0.03, "{fps} Hz: body joints differ by {j95:.4} (p95) / {jmax:.4} rad");
        assert!(rmax <= 1e-3, "{fps} Hz: root differs by {rmax} m");
        assert!(hmax <= 1e-3, "{fps} Hz: resampled human wrists differ by {hmax} m");
        assert!(gmax <= 0.005, "{fps} Hz: action gates differ by {gmax}");
        assert!(wmax <= wrist_tol, "{fps} Hz: wrist targets differ by {wmax} m, over {wrist_tol} m (wrists up to {wrist_speed:.2} m/s)");
    }
}
