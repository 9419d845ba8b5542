"""HandRetargeter per frame (dex-retargeting's call shape) against `bodyhand hands`."""

import json

import numpy as np
import pytest

import bodyhand
from conftest import REAL, ROBOT, run_cli

CLIP = REAL / "perception_neuron_milad.bvh"


@pytest.fixture(scope="module")
def robot():
    return bodyhand.Robot(str(ROBOT))


def test_per_frame_matches_the_command(robot, tmp_path):
    run_cli("hands", "--input", CLIP, "--out", tmp_path / "hands.json")
    cli = json.loads((tmp_path / "hands.json").read_text())
    cli_targets = np.array(cli["targets"])
    clip = bodyhand.load_motion(str(CLIP))
    keypoints = clip.hand_keypoints
    assert cli_targets.shape == (len(clip), len(robot.hand_joint_names))
    columns = {name: i for i, name in enumerate(cli["joints"])}
    for side_index, side in enumerate(["left", "right"]):
        hand = bodyhand.HandRetargeter(robot, side)
        beta = hand.calibrate_to_subject(keypoints[:, side_index])
        assert beta == pytest.approx(cli["beta"][side_index], abs=1e-12)
        cols = [columns[n] for n in hand.joint_names]
        per_frame = np.stack([hand.retarget(keypoints[t, side_index]) for t in range(len(clip))])
        assert per_frame.shape == (len(clip), len(hand.joint_names))
        assert np.max(np.abs(per_frame - cli_targets[:, cols])) <= 1e-9
        # The fingers move in this clip: the targets are not a constant pose.
        assert np.ptp(per_frame, axis=0).max() > 0.05
        # A whole sequence in one call is the same frame-by-frame run.
        hand.reset()
        assert np.array_equal(hand.retarget(keypoints[:, side_index]), per_frame)


def test_shapes_and_bad_input(robot):
    hand = bodyhand.HandRetargeter(robot, "right")
    assert hand.side == "right" and len(hand.joint_names) == 16
    with pytest.raises(bodyhand.BodyhandError, match=r"expected \(21, 3\) or \(T, 21, 3\)"):
        hand.retarget(np.zeros((20, 3)))
    # Degenerate keypoints (all at one point) keep the previous targets and say why.
    q = hand.retarget(np.zeros((21, 3)))
    assert hand.last_held is not None and q.shape == (16,)
    with pytest.raises(bodyhand.BodyhandError, match="no middle hand"):
        bodyhand.HandRetargeter(robot, "middle")
