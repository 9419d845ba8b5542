//! Authoring tool for `assets/robots/ao29/ao29.xml` (`cargo xtask gen-ao29`).
//!
//! The MJCF is the source of truth at run time; this generator only keeps the two
//! mirrored hands and the armature-derived PD gains consistent while the model is
//! being designed. Dimensions are metres, masses kilograms, the robot faces +X.

use std::fmt::Write;

/// SONIC/BeyondMimic gain rule: Kp = armature·ω², Kd = 2ζ·armature·ω.
const OMEGA: f64 = 2.0 * std::f64::consts::PI * 10.0;
const ZETA: f64 = 2.0;

struct Joint {
    name: String,
    range: [f64; 2],
    armature: f64,
    effort: f64,
    home: f64,
    actuated: bool,
}

#[derive(Default)]
struct Gen {
    xml: String,
    joints: Vec<Joint>, // tree (qpos) order
    equalities: Vec<String>,
    depth: usize,
}

fn f(v: f64) -> String {
    let s = format!("{v:.5}");
    let s = s.trim_end_matches('0').trim_end_matches('.').to_string();
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}
fn v3(v: [f64; 3]) -> String {
    format!("{} {} {}", f(v[0]), f(v[1]), f(v[2]))
}

impl Gen {
    fn line(&mut self, s: &str) {
        for _ in 0..self.depth {
            self.xml.push_str("  ");
        }
        self.xml.push_str(s);
        self.xml.push('\n');
    }
    fn open(&mut self, s: &str) {
        self.line(s);
        self.depth += 1;
    }
    fn close(&mut self, tag: &str) {
        self.depth -= 1;
        self.line(&format!("</{tag}>"));
    }
    #[allow(clippy::too_many_arguments)]
    fn joint(&mut self, name: &str, axis: [f64; 3], range: [f64; 2], armature: f64, effort: f64, home: f64, actuated: bool) {
        let damping = if actuated { 0.0 } else { 0.002 };
        // Dry friction only on the body joints: on the fingers 0.002 N·m changed no plant
        // figure by more than 0.3% but added one constraint row per hand joint (46 of
        // 106), which made the constraint solver the largest part of every mj_step.
        self.line(&format!(
            "<joint name=\"{name}\" axis=\"{}\" range=\"{} {}\" armature=\"{}\" damping=\"{}\" frictionloss=\"{}\"/>",
            v3(axis),
            f(range[0]),
            f(range[1]),
            f(armature),
            f(damping),
            f(if effort > 5.0 { 0.1 } else { 0.0 })
        ));
        self.joints.push(Joint { name: name.into(), range, armature, effort, home, actuated });
    }
    fn capsule(&mut self, from: [f64; 3], to: [f64; 3], r: f64, mass: f64, class: &str) {
        self.line(&format!(
            "<geom class=\"{class}\" type=\"capsule\" fromto=\"{} {}\" size=\"{}\" mass=\"{}\"/>",
            v3(from),
            v3(to),
            f(r),
            f(mass)
        ));
    }
    fn site(&mut self, name: &str, pos: [f64; 3], quat: Option<[f64; 4]>) {
        match quat {
            Some(q) => self.line(&format!(
                "<site name=\"{name}\" pos=\"{}\" quat=\"{} {} {} {}\" size=\"0.008\"/>",
                v3(pos),
                f(q[0]),
                f(q[1]),
                f(q[2]),
                f(q[3])
            )),
            None => self.line(&format!("<site name=\"{name}\" pos=\"{}\" size=\"0.008\"/>", v3(pos))),
        }
    }

    fn leg(&mut self, p: &str, s: f64) {
        let roll_home = 0.0;
        self.open(&format!("<body name=\"{p}thigh\" pos=\"0 {} -0.06\">", f(0.10 * s)));
        self.joint(&format!("{p}hip_pitch"), [0., 1., 0.], [-2.4, 2.0], 0.08, 120.0, -0.06, true);
        self.joint(&format!("{p}hip_roll"), [1., 0., 0.], if s > 0.0 { [-0.5, 2.6] } else { [-2.6, 0.5] }, 0.08, 120.0, roll_home, true);
        self.joint(&format!("{p}hip_yaw"), [0., 0., 1.], [-2.6, 2.6], 0.05, 88.0, 0.0, true);
        self.capsule([0., 0., -0.03], [0., 0., -0.33], 0.055, 5.0, "body");
        self.open("<body name=\"{p}shin\" pos=\"0 0 -0.37\">".replace("{p}", p).as_str());
        self.joint(&format!("{p}knee"), [0., 1., 0.], [-0.08, 2.6], 0.12, 200.0, 0.12, true);
        self.capsule([0., 0., -0.03], [0., 0., -0.33], 0.045, 2.6, "body");
        self.open(&format!("<body name=\"{p}foot\" pos=\"0 0 -0.37\">"));
        self.joint(&format!("{p}ankle_pitch"), [0., 1., 0.], [-0.87, 0.52], 0.1, 80.0, -0.06, true);
        self.joint(&format!("{p}ankle_roll"), [1., 0., 0.], [-0.26, 0.26], 0.1, 80.0, 0.0, true);
        self.line("<geom class=\"foot\" type=\"box\" pos=\"0.035 0 -0.045\" size=\"0.11 0.045 0.015\" mass=\"0.9\"/>");
        self.site(&format!("{p}ankle"), [0., 0., 0.], None);
        for (tag, x, y) in [("fl", 0.145, 0.045), ("fr", 0.145, -0.045), ("bl", -0.075, 0.045), ("br", -0.075, -0.045)] {
            self.site(&format!("{p}foot_{tag}"), [x, y, -0.06], None);
        }
        self.close("body");
        self.close("body");
        self.close("body");
    }

    /// One hand in its palm frame: x = palm normal, z = wrist→middle finger,
    /// `s` = the side of the thumb along y (left −1, right +1).
    fn hand(&mut self, p: &str, s: f64) {
        fn unit(v: [f64; 3]) -> [f64; 3] {
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            [v[0] / n, v[1] / n, v[2] / n]
        }
        fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
            [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
        }
        // The palm is offset away from the thumb so that the middle finger sits on z.
        self.line(&format!(
            "<geom class=\"hand\" type=\"box\" pos=\"0 {} 0.045\" size=\"0.011 0.040 0.045\" mass=\"0.25\"/>",
            f(-0.004 * s)
        ));
        self.site(&format!("{p}wrist"), [0., 0., 0.], None);
        self.site(&format!("{p}palm"), [0., 0., 0.045], None);
        let (arm_f, eff_f) = (0.0012, 0.8);
        // Thumb, human-sized (metacarpal 46 mm, proximal 34 mm, distal 29 mm), its CMC at
        // the palm's thumb-side base. The metacarpal frame's z runs along the thumb at
        // rest (sideways and up), its x is the flexion axis shared by CMC flexion, MCP
        // and IP. The opposition axis leans toward the palm normal: every fingertip lies
        // in one of the flexion planes it sweeps, so the thumb can oppose each finger.
        let rest_dir = unit([0.0, 0.8 * s, 0.6]);
        let opposition = unit([0.3, 0.0, 1.0]);
        let mut flex = unit(cross(rest_dir, opposition));
        if cross(flex, rest_dir)[1] * s > 0.0 {
            flex = [-flex[0], -flex[1], -flex[2]]; // positive flexion turns the thumb toward the fingers
        }
        let side = cross(rest_dir, flex);
        let rot = [[flex[0], side[0], rest_dir[0]], [flex[1], side[1], rest_dir[1]], [flex[2], side[2], rest_dir[2]]];
        let tr = rot[0][0] + rot[1][1] + rot[2][2];
        let q = if tr > 0.0 {
            let w = (tr + 1.0).sqrt() * 2.0;
            [0.25 * w, (rot[2][1] - rot[1][2]) / w, (rot[0][2] - rot[2][0]) / w, (rot[1][0] - rot[0][1]) / w]
        } else if rot[0][0] > rot[1][1] && rot[0][0] > rot[2][2] {
            let w = (1.0 + rot[0][0] - rot[1][1] - rot[2][2]).sqrt() * 2.0;
            [(rot[2][1] - rot[1][2]) / w, 0.25 * w, (rot[0][1] + rot[1][0]) / w, (rot[0][2] + rot[2][0]) / w]
        } else if rot[1][1] > rot[2][2] {
            let w = (1.0 + rot[1][1] - rot[0][0] - rot[2][2]).sqrt() * 2.0;
            [(rot[0][2] - rot[2][0]) / w, (rot[0][1] + rot[1][0]) / w, 0.25 * w, (rot[1][2] + rot[2][1]) / w]
        } else {
            let w = (1.0 + rot[2][2] - rot[0][0] - rot[1][1]).sqrt() * 2.0;
            [(rot[1][0] - rot[0][1]) / w, (rot[0][2] + rot[2][0]) / w, (rot[1][2] + rot[2][1]) / w, 0.25 * w]
        };
        // Opposition (positive toward the palm normal), in the metacarpal frame.
        let a = [-s * opposition[0], -s * opposition[1], -s * opposition[2]];
        let abd_axis = [
            rot[0][0] * a[0] + rot[1][0] * a[1] + rot[2][0] * a[2],
            rot[0][1] * a[0] + rot[1][1] * a[1] + rot[2][1] * a[2],
            rot[0][2] * a[0] + rot[1][2] * a[1] + rot[2][2] * a[2],
        ];
        self.open(&format!(
            "<body name=\"{p}thumb_meta\" pos=\"0.015 {} 0.035\" quat=\"{} {} {} {}\">",
            f(0.020 * s),
            f(q[0]),
            f(q[1]),
            f(q[2]),
            f(q[3])
        ));
        self.joint(&format!("{p}thumb_cmc_abd"), abd_axis, [0.0, 1.8], arm_f, eff_f, 0.35, true);
        self.joint(&format!("{p}thumb_cmc_flex"), [1., 0., 0.], [-0.3, 1.2], arm_f, eff_f, 0.1, true);
        self.capsule([0., 0., 0.], [0., 0., 0.046], 0.010, 0.022, "finger");
        self.open(&format!("<body name=\"{p}thumb_prox\" pos=\"0 0 0.046\">"));
        self.joint(&format!("{p}thumb_mcp"), [1., 0., 0.], [-0.2, 1.0], arm_f, eff_f, 0.1, true);
        self.capsule([0., 0., 0.], [0., 0., 0.034], 0.009, 0.013, "finger");
        self.open(&format!("<body name=\"{p}thumb_dist\" pos=\"0 0 0.034\">"));
        self.joint(&format!("{p}thumb_ip"), [1., 0., 0.], [-0.2, 1.3], arm_f, eff_f, 0.1, true);
        self.capsule([0., 0., 0.], [0., 0., 0.0205], 0.0085, 0.008, "finger");
        self.site(&format!("{p}thumb_tip"), [0., 0., 0.029], None);
        self.close("body");
        self.close("body");
        self.close("body");
        // name, lateral offset (toward the thumb is +), base height, phalanx lengths, radius
        let fingers = [
            ("index", 0.023, 0.090, [0.038, 0.024, 0.020], 0.0085),
            ("middle", 0.0, 0.093, [0.042, 0.027, 0.021], 0.0085),
            ("ring", -0.018, 0.090, [0.039, 0.025, 0.020], 0.0082),
            ("little", -0.034, 0.083, [0.031, 0.019, 0.018], 0.0075),
        ];
        for (name, y, z, len, r) in fingers {
            self.open(&format!("<body name=\"{p}{name}_prox\" pos=\"0 {} {}\">", f(y * s), f(z)));
            self.joint(&format!("{p}{name}_mcp_abd"), [1., 0., 0.], [-0.35, 0.35], arm_f, eff_f, 0.0, true);
            self.joint(&format!("{p}{name}_mcp_flex"), [0., 1., 0.], [-0.2, 1.6], arm_f, eff_f, 0.2, true);
            self.capsule([0., 0., 0.], [0., 0., len[0]], r, 0.015, "finger");
            self.open(&format!("<body name=\"{p}{name}_mid\" pos=\"0 0 {}\">", f(len[0])));
            self.joint(&format!("{p}{name}_pip"), [0., 1., 0.], [0.0, 1.75], arm_f, eff_f, 0.2, true);
            self.capsule([0., 0., 0.], [0., 0., len[1]], r * 0.95, 0.01, "finger");
            self.open(&format!("<body name=\"{p}{name}_dist\" pos=\"0 0 {}\">", f(len[1])));
            self.joint(&format!("{p}{name}_dip"), [0., 1., 0.], [0.0, 1.25], arm_f * 0.5, 0.0, 0.14, false);
            self.capsule([0., 0., 0.], [0., 0., len[2] - r], r * 0.9, 0.006, "finger");
            self.site(&format!("{p}{name}_tip"), [0., 0., len[2]], None);
            self.close("body");
            self.close("body");
            self.close("body");
            self.equalities.push(format!(
                "<joint name=\"{p}{name}_dip_couple\" joint1=\"{p}{name}_dip\" joint2=\"{p}{name}_pip\" polycoef=\"0 0.7 0 0 0\" solref=\"0.005 1\"/>"
            ));
        }
    }

    fn arm(&mut self, p: &str, s: f64) {
        self.open(&format!("<body name=\"{p}upper_arm\" pos=\"0 {} 0.40\">", f(0.175 * s)));
        self.joint(&format!("{p}shoulder_pitch"), [0., 1., 0.], [-3.1, 2.6], 0.012, 25.0, 0.0, true);
        self.joint(
            &format!("{p}shoulder_roll"),
            [1., 0., 0.],
            if s > 0.0 { [-0.3, 2.8] } else { [-2.8, 0.3] },
            0.012,
            25.0,
            0.12 * s,
            true,
        );
        self.joint(&format!("{p}shoulder_yaw"), [0., 0., 1.], [-2.6, 2.6], 0.01, 25.0, 0.0, true);
        self.capsule([0., 0., -0.02], [0., 0., -0.22], 0.038, 1.4, "body");
        self.open(&format!("<body name=\"{p}forearm\" pos=\"0 0 -0.25\">"));
        self.joint(&format!("{p}elbow"), [0., -1., 0.], [-0.1, 2.5], 0.01, 25.0, 0.3, true);
        self.capsule([0., 0., -0.02], [0., 0., -0.19], 0.032, 0.9, "body");
        // Hand body frame = palm frame (x palm normal, z toward the fingers) with the
        // arm hanging and the palm facing the thigh.
        // Five digits as written into the MJCF (the bundled ao29.xml), not 1/sqrt(2).
        #[allow(clippy::approx_constant)]
        let q = if s > 0.0 { [0.0, 0.70711, -0.70711, 0.0] } else { [0.0, 0.70711, 0.70711, 0.0] };
        self.open(&format!("<body name=\"{p}hand\" pos=\"0 0 -0.22\" quat=\"{} {} {} {}\">", f(q[0]), f(q[1]), f(q[2]), f(q[3])));
        self.joint(&format!("{p}wrist_yaw"), [0., 0., 1.], [-2.6, 2.6], 0.004, 5.0, 0.0, true);
        self.joint(&format!("{p}wrist_pitch"), [0., 1., 0.], [-1.4, 1.4], 0.004, 5.0, 0.0, true);
        self.joint(&format!("{p}wrist_roll"), [1., 0., 0.], [-0.6, 0.6], 0.004, 5.0, 0.0, true);
        // thumb side along the palm frame's y: left −1, right +1 (see the site frames)
        self.hand(p, -s);
        self.close("body");
        self.close("body");
        self.close("body");
    }
}

pub fn generate() -> String {
    let mut g = Gen::default();
    let pelvis_z = 0.06 + 0.37 * (0.06f64).cos() + 0.37 * (0.06f64).cos() + 0.06 + 0.0005;
    g.open("<mujoco model=\"ao29\">");
    g.line("<!-- Generated by `cargo xtask gen-ao29` (xtask/src/ao29.rs); edit there. -->");
    g.line("<compiler angle=\"radian\" autolimits=\"true\"/>");
    g.line("<option timestep=\"0.005\" integrator=\"implicitfast\" cone=\"pyramidal\"/>");
    g.line("<size memory=\"8M\"/>");
    g.open("<default>");
    g.open("<default class=\"body\">");
    g.line("<geom contype=\"1\" conaffinity=\"3\" condim=\"3\" friction=\"0.8 0.02 0.01\" rgba=\"0.75 0.77 0.8 1\"/>");
    g.close("default");
    g.open("<default class=\"foot\">");
    g.line("<geom contype=\"1\" conaffinity=\"3\" condim=\"3\" friction=\"1.0 0.02 0.01\" rgba=\"0.3 0.3 0.35 1\"/>");
    g.close("default");
    g.open("<default class=\"hand\">");
    g.line("<geom contype=\"1\" conaffinity=\"3\" condim=\"3\" friction=\"1.0 0.02 0.01\" rgba=\"0.25 0.45 0.7 1\"/>");
    g.close("default");
    g.open("<default class=\"finger\">");
    g.line("<geom contype=\"2\" conaffinity=\"1\" condim=\"3\" friction=\"1.0 0.02 0.01\" rgba=\"0.3 0.55 0.8 1\"/>");
    g.close("default");
    g.close("default");
    g.open("<worldbody>");
    g.line("<light pos=\"0 0 3\" dir=\"0 0 -1\" directional=\"true\"/>");
    g.line("<geom name=\"floor\" type=\"plane\" size=\"0 0 0.05\" rgba=\"0.8 0.8 0.8 1\" friction=\"1.0 0.02 0.01\"/>");
    g.open(&format!("<body name=\"pelvis\" pos=\"0 0 {}\">", f(pelvis_z)));
    g.line("<freejoint name=\"root\"/>");
    g.line("<geom class=\"body\" type=\"capsule\" fromto=\"0 -0.07 0 0 0.07 0\" size=\"0.075\" mass=\"8\"/>");
    g.site("pelvis", [0., 0., 0.], None);
    g.leg("l_", 1.0);
    g.leg("r_", -1.0);
    g.open("<body name=\"torso\" pos=\"0 0 0.07\">");
    g.joint("waist_yaw", [0., 0., 1.], [-2.6, 2.6], 0.03, 88.0, 0.0, true);
    g.capsule([0., 0., 0.03], [0., 0., 0.17], 0.09, 5.0, "body");
    g.line("<geom class=\"body\" type=\"box\" pos=\"0 0 0.29\" size=\"0.08 0.11 0.10\" mass=\"10\"/>");
    g.open("<body name=\"head\" pos=\"0 0 0.48\">");
    g.joint("head_yaw", [0., 0., 1.], [-1.5, 1.5], 0.003, 10.0, 0.0, true);
    g.joint("head_pitch", [0., 1., 0.], [-0.8, 0.8], 0.003, 10.0, 0.0, true);
    g.line("<geom class=\"body\" type=\"sphere\" pos=\"0.01 0 0.10\" size=\"0.095\" mass=\"3.5\"/>");
    g.site("head", [0., 0., 0.10], None);
    g.close("body");
    g.arm("l_", 1.0);
    g.arm("r_", -1.0);
    g.close("body");
    g.close("body");
    g.close("worldbody");

    // The thumb's proximal phalanx sits against the palm at rest; it is not a self-collision.
    g.open("<contact>");
    g.line("<exclude body1=\"l_hand\" body2=\"l_thumb_prox\"/>");
    g.line("<exclude body1=\"r_hand\" body2=\"r_thumb_prox\"/>");
    g.close("contact");
    g.open("<equality>");
    for e in g.equalities.clone() {
        g.line(&e);
    }
    g.close("equality");

    g.open("<actuator>");
    let acts: Vec<_> = g
        .joints
        .iter()
        .filter(|j| j.actuated)
        .map(|j| {
            let kp = j.armature * OMEGA * OMEGA;
            let kd = 2.0 * ZETA * j.armature * OMEGA;
            format!(
                "<position name=\"{}\" joint=\"{}\" kp=\"{}\" kv=\"{}\" ctrlrange=\"{} {}\" forcerange=\"{} {}\"/>",
                j.name,
                j.name,
                f(kp),
                f(kd),
                f(j.range[0]),
                f(j.range[1]),
                f(-j.effort),
                f(j.effort)
            )
        })
        .collect();
    for a in acts {
        g.line(&a);
    }
    g.close("actuator");

    let mut qpos = format!("0 0 {} 1 0 0 0", f(pelvis_z));
    let mut ctrl = String::new();
    for j in &g.joints {
        let _ = write!(qpos, " {}", f(j.home));
        if j.actuated {
            let _ = write!(ctrl, "{} ", f(j.home));
        }
    }
    g.open("<keyframe>");
    g.line(&format!("<key name=\"home\" qpos=\"{qpos}\" ctrl=\"{}\"/>", ctrl.trim_end()));
    g.close("keyframe");
    g.close("mujoco");
    g.xml
}
