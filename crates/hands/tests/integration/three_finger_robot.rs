//! A robot written by the tests with three-finger hands (thumb, index, middle; 6 active
//! joints and 2 passive distal joints per hand, one coupled by an MJCF equality, one by
//! the hand config), 14 body DoF (the hand-less `mini` with wrists), palm frames on a
//! welded palm body and fingertips given as body + offset. Shared by the hands tests and
//! the plant's (`#[path]`-included there).

#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// One hand: wrist body `{s}hand` (child of the forearm), a welded palm body, three
/// fingers. `m` mirrors y; flexion curls the fingers toward the palm side (-y on the
/// left hand, +y on the right).
pub fn hand_xml(s: &str, m: f64) -> String {
    let flex = if m > 0.0 { "-1.6 0" } else { "0 1.6" };
    let abd = if m > 0.0 { "-0.9 0.2" } else { "-0.2 0.9" };
    format!(
        r#"
          <body name="{s}hand" pos="0 0 -0.2">
            <joint name="{s}wrist" axis="0 0 1" range="-1.5 1.5" armature="0.005"/>
            <geom type="box" size="0.02 0.012 0.03" pos="0 0 -0.03" mass="0.2"/>
            <body name="{s}palm" pos="0 {py} -0.035"/>
            <body name="{s}thumb_base" pos="0.025 {ty} -0.02">
              <joint name="{s}thumb_abd" axis="1 0 0" range="{abd}" armature="0.001"/>
              <joint name="{s}thumb_flex" axis="0 1 0" range="0 1.2" armature="0.001"/>
              <geom type="capsule" fromto="0 0 0 0.02 0 -0.02" size="0.007" mass="0.02"/>
              <body name="{s}thumb_distal" pos="0.02 0 -0.02">
                <geom type="capsule" fromto="0 0 0 0.018 0 -0.018" size="0.006" mass="0.01"/>
              </body>
            </body>
            <body name="{s}index_proximal" pos="0.012 0 -0.06">
              <joint name="{s}index_mcp" axis="1 0 0" range="{flex}" armature="0.001"/>
              <geom type="capsule" fromto="0 0 0 0 0 -0.035" size="0.007" mass="0.02"/>
              <body name="{s}index_middle" pos="0 0 -0.035">
                <joint name="{s}index_pip" axis="1 0 0" range="{flex}" armature="0.001"/>
                <geom type="capsule" fromto="0 0 0 0 0 -0.025" size="0.006" mass="0.01"/>
                <body name="{s}index_distal" pos="0 0 -0.025">
                  <joint name="{s}index_dip" axis="1 0 0" range="{flex}" armature="0.001"/>
                  <geom type="capsule" fromto="0 0 0 0 0 -0.018" size="0.006" mass="0.01"/>
                </body>
              </body>
            </body>
            <body name="{s}middle_proximal" pos="-0.012 0 -0.06">
              <joint name="{s}middle_mcp" axis="1 0 0" range="{flex}" armature="0.001"/>
              <geom type="capsule" fromto="0 0 0 0 0 -0.038" size="0.007" mass="0.02"/>
              <body name="{s}middle_middle" pos="0 0 -0.038">
                <joint name="{s}middle_pip" axis="1 0 0" range="{flex}" armature="0.001"/>
                <geom type="capsule" fromto="0 0 0 0 0 -0.027" size="0.006" mass="0.01"/>
                <body name="{s}middle_distal" pos="0 0 -0.027">
                  <joint name="{s}middle_dip" axis="1 0 0" range="{flex}" armature="0.001"/>
                  <geom type="capsule" fromto="0 0 0 0 0 -0.019" size="0.006" mass="0.01"/>
                </body>
              </body>
            </body>
          </body>"#,
        py = -0.012 * m,
        ty = -0.012 * m,
    )
}

pub fn robot_xml() -> String {
    let mini = include_str!("../../../robot/tests/mini.xml");
    let mut xml = mini
        .replace("<site name=\"lhand_site\" pos=\"0 0 -0.2\"/>", &hand_xml("l", 1.0))
        .replace("<site name=\"rhand_site\" pos=\"0 0 -0.2\"/>", &hand_xml("r", -1.0));
    let mut acts = String::new();
    for s in ["l", "r"] {
        acts += &format!("    <position joint=\"{s}wrist\" kp=\"5\" kv=\"0.2\" forcerange=\"-3 3\"/>\n");
        for j in ["thumb_abd", "thumb_flex", "index_mcp", "index_pip", "middle_mcp", "middle_pip"] {
            acts += &format!("    <position joint=\"{s}{j}\" kp=\"1\" kv=\"0.05\"/>\n");
        }
    }
    xml = xml.replace("  </actuator>", &format!("{acts}  </actuator>\n  <equality>\n    <joint joint1=\"lmiddle_dip\" joint2=\"lmiddle_pip\" polycoef=\"0 1 0 0 0\"/>\n    <joint joint1=\"rmiddle_dip\" joint2=\"rmiddle_pip\" polycoef=\"0 1 0 0 0\"/>\n  </equality>"));
    // effort limits of the finger joints on the joints themselves
    for s in ["l", "r"] {
        for j in ["thumb_abd", "thumb_flex", "index_mcp", "index_pip", "middle_mcp", "middle_pip"] {
            xml = xml.replace(&format!("<joint name=\"{s}{j}\" "), &format!("<joint name=\"{s}{j}\" actuatorfrcrange=\"-1 1\" "));
        }
    }
    // the keyframe gains the wrists and the hand joints (zeros)
    xml.replace("0 0.1 -0.3  0 -0.1 -0.3\"", "0 0.1 -0.3 0 0 0 0 0 0 0 0 0  0 -0.1 -0.3 0 0 0 0 0 0 0 0 0\"")
}

pub const PROFILE_TAIL: &str = r#"
[[group]]
name = "wrists"
kind = "body"
residual_bound = 0.2
joints = ["lwrist", "rwrist"]

[[group]]
name = "left_hand"
kind = "hand"
residual_bound = 0.1
joints = ["lthumb_abd", "lthumb_flex", "lindex_mcp", "lindex_pip", "lmiddle_mcp", "lmiddle_pip"]

[[group]]
name = "right_hand"
kind = "hand"
residual_bound = 0.1
joints = ["rthumb_abd", "rthumb_flex", "rindex_mcp", "rindex_pip", "rmiddle_mcp", "rmiddle_pip"]

[hands]
config = "three_hands.toml"

[hands.left]
group = "left_hand"
palm_site = { body = "lpalm", quat = [0.7071068, 0.0, 0.0, 0.7071068] }
wrist_site = { body = "lhand" }
fingers = ["thumb", "index", "middle"]
tips = [
  { body = "lthumb_distal", offset = [0.018, 0.0, -0.018] },
  { body = "lindex_distal", offset = [0.0, 0.0, -0.024] },
  { body = "lmiddle_distal", offset = [0.0, 0.0, -0.025] },
]

[hands.right]
group = "right_hand"
palm_site = { body = "rpalm", quat = [0.7071068, 0.0, 0.0, -0.7071068] }
wrist_site = { body = "rhand" }
fingers = ["thumb", "index", "middle"]
tips = [
  { body = "rthumb_distal", offset = [0.018, 0.0, -0.018] },
  { body = "rindex_distal", offset = [0.0, 0.0, -0.024] },
  { body = "rmiddle_distal", offset = [0.0, 0.0, -0.025] },
]
"#;

/// The palm frames above: z wrist -> fingers is world -z at home, x the palm normal
/// (the side the fingers curl to), y = z × x. A quaternion turning the body frame into
/// (x, y, z) = (∓y, ±x?, -z) is built here numerically instead of by hand.
pub fn palm_quat(left: bool) -> [f64; 4] {
    let x: [f64; 3] = if left { [0.0, -1.0, 0.0] } else { [0.0, 1.0, 0.0] };
    let z: [f64; 3] = [0.0, 0.0, -1.0];
    let y = [z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]];
    let r = [[x[0], y[0], z[0]], [x[1], y[1], z[1]], [x[2], y[2], z[2]]];
    let w = (1.0 + r[0][0] + r[1][1] + r[2][2]).max(0.0).sqrt() / 2.0;
    if w > 1e-6 {
        return [w, (r[2][1] - r[1][2]) / (4.0 * w), (r[0][2] - r[2][0]) / (4.0 * w), (r[1][0] - r[0][1]) / (4.0 * w)];
    }
    // 180 degree rotations
    let xx = ((1.0 + r[0][0] - r[1][1] - r[2][2]).max(0.0)).sqrt() / 2.0;
    if xx > 1e-6 {
        return [0.0, xx, (r[0][1] + r[1][0]) / (4.0 * xx), (r[0][2] + r[2][0]) / (4.0 * xx)];
    }
    let yy = ((1.0 - r[0][0] + r[1][1] - r[2][2]).max(0.0)).sqrt() / 2.0;
    [0.0, (r[0][1] + r[1][0]) / (4.0 * yy), yy, (r[1][2] + r[2][1]) / (4.0 * yy)]
}

pub fn hands_config_text() -> String {
    let base = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/robots/ao29/hands.toml")).unwrap();
    // the index distal joints have no equality in the MJCF: the config couples them
    format!("{base}\n[[coupling]]\njoint = \"lindex_dip\"\nsource = \"lindex_pip\"\nratio = 0.8\n\n[[coupling]]\njoint = \"rindex_dip\"\nsource = \"rindex_pip\"\nratio = 0.8\n")
}

pub fn write_robot(dir: &Path) -> PathBuf {
    std::fs::write(dir.join("three.xml"), robot_xml()).unwrap();
    let mini =
        include_str!("../../../robot/tests/mini.toml").replace("mini.xml", "three.xml").replace("name = \"mini\"", "name = \"three\"");
    let fmt = |q: [f64; 4]| format!("[{}, {}, {}, {}]", q[0], q[1], q[2], q[3]);
    let tail = PROFILE_TAIL
        .replace("[0.7071068, 0.0, 0.0, 0.7071068]", &fmt(palm_quat(true)))
        .replace("[0.7071068, 0.0, 0.0, -0.7071068]", &fmt(palm_quat(false)));
    let profile = format!(
        "{}\n{tail}",
        mini.replace("site = \"lhand_site\"", "site = { body = \"lhand\" }")
            .replace("site = \"rhand_site\"", "site = { body = \"rhand\" }")
    );
    let p = dir.join("three.toml");
    std::fs::write(&p, profile).unwrap();
    std::fs::write(dir.join("three_hands.toml"), hands_config_text()).unwrap();
    p
}
