"""load_motion, Robot, calibrate and Retargeter on the bundled real clips, against the
command's files byte for byte."""

import filecmp

import numpy as np
import pytest

import bodyhand
from conftest import PAIRS, REAL, ROBOT, cli_json, run_cli


@pytest.fixture(scope="module")
def robot():
    return bodyhand.Robot(str(ROBOT))


def test_load_motion_bvh_real_clip():
    clip = bodyhand.load_motion(str(REAL / "cmu_walk.bvh"))
    t = len(clip)
    assert t == 240 and abs(clip.fps - 120.0) < 1e-3
    assert clip.body_pos.shape == (t, 22, 3) and clip.body_quat.shape == (t, 22, 4)
    assert clip.hand_keypoints.shape == (t, 2, 21, 3) and clip.wrist_quat.shape == (t, 2, 4)
    assert clip.flags["no_fingers_in_source"]
    # Z up, metres: the head is above the pelvis by a human amount, quaternions are unit.
    head_over_pelvis = clip.body_pos[:, 15, 2] - clip.body_pos[:, 0, 2]
    assert np.all((head_over_pelvis > 0.3) & (head_over_pelvis < 1.0))
    assert np.allclose(np.linalg.norm(clip.body_quat, axis=-1), 1.0, atol=1e-9)
    fingers = bodyhand.load_motion(str(REAL / "perception_neuron_milad.bvh"))
    assert not fingers.flags["no_fingers_in_source"] and all(fingers.flags["finger_mask"])


def test_clip_file_round_trip(tmp_path):
    clip = bodyhand.load_motion(str(REAL / "mixamo_freebvh.bvh"))
    path = tmp_path / "m.hclip"
    clip.save(str(path))
    back = bodyhand.load_motion(str(path))
    assert back.name == clip.name and len(back) == len(clip)
    assert np.array_equal(back.body_pos, clip.body_pos) and np.array_equal(back.hand_keypoints, clip.hand_keypoints)


def test_robot_profile(robot):
    assert robot.name == "ao29" and robot.hands == ["left", "right"]
    assert len(robot.body_joint_names) == 29 and len(robot.hand_joint_names) == 32
    assert robot.default_qpos.shape == (robot.nq,)


def test_errors_carry_the_command_line(tmp_path):
    bad = tmp_path / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n")
    for call, args in [
        (lambda: bodyhand.load_motion(str(bad)), ["motion", "inspect", bad]),
        (lambda: bodyhand.Robot(str(tmp_path / "none.toml")), ["robot", "info", "--robot", tmp_path / "none.toml"]),
    ]:
        with pytest.raises(bodyhand.BodyhandError) as e:
            call()
        p = run_cli(*args, check=False)
        assert p.returncode != 0
        line = [l for l in p.stderr.splitlines() if l.startswith("error: ")][-1]
        assert str(e.value) == line[len("error: "):]
        assert "\n" not in str(e.value)


def test_calibrate_and_retarget_match_the_command(robot, tmp_path):
    clip_path = REAL / "cmu_walk.bvh"
    run_cli("calibrate", "--out", tmp_path / "cal.json")
    summary = cli_json("retarget", "--calib", tmp_path / "cal.json", "--input", clip_path, "--out", tmp_path / "cli")

    cal = bodyhand.calibrate(robot, str(PAIRS), "triaxial")
    cal.save(str(tmp_path / "cal_py.json"))
    assert filecmp.cmp(tmp_path / "cal.json", tmp_path / "cal_py.json", shallow=False)

    out = bodyhand.Retargeter(robot, cal).retarget(bodyhand.load_motion(str(clip_path)))
    t = 240
    assert out.qpos.shape == (t, robot.nq)
    assert out.pos_err.shape == (t, len(out.effectors)) and out.effectors[0] == "root"
    # The per-frame errors are the ones the command's summary averages.
    wrists = [out.effectors.index("left_wrist"), out.effectors.index("right_wrist")]
    assert 1e3 * np.mean(out.pos_err[:, wrists]) == pytest.approx(summary["wrist_mm"], rel=1e-9)
    assert 1e3 * np.mean(out.pos_err[:, 0]) == pytest.approx(summary["root_mm"], rel=1e-9)
    out.save(str(tmp_path / "py.npz"))
    assert filecmp.cmp(tmp_path / "cli/cmu_walk.retarget.npz", tmp_path / "py.npz", shallow=False)
    saved = np.load(tmp_path / "cli/cmu_walk.retarget.npz")
    assert np.array_equal(saved["qpos"], out.qpos)

    with pytest.raises(bodyhand.BodyhandError, match="expected triaxial or scalar"):
        bodyhand.calibrate(robot, str(PAIRS), "cubic")
