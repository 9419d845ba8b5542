"""bodyhand.teleop.Sender: frames out as XR datagrams the runtime's decoder reads back."""

import socket

import numpy as np
import pytest

import bodyhand
from conftest import REAL


def test_sender_round_trip():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(5.0)
    port = rx.getsockname()[1]
    clip = bodyhand.load_motion(str(REAL / "perception_neuron_milad.bvh"))
    sender = bodyhand.teleop.Sender(f"127.0.0.1:{port}", stream_id=77)
    try:
        for t in range(3):
            seq = sender.send(clip.body_pos[t], clip.body_quat[t], clip.hand_keypoints[t], clip.wrist_quat[t], time=t * 0.02)
            assert seq == t
            got = bodyhand.teleop.decode_packet(rx.recv(4096))
            assert got["seq"] == t and got["stream_id"] == 77 and got["mode"] == "engaged" and not got["tagged"]
            assert got["time"] == pytest.approx(t * 0.02)
            # Positions travel as float32.
            assert np.max(np.abs(got["body_pos"] - clip.body_pos[t])) < 1e-5
        sender.set_mode("estop")
        sender.send_clip_frame(clip, 5)
        got = bodyhand.teleop.decode_packet(rx.recv(4096))
        assert got["seq"] == 3 and got["mode"] == "estop"
        assert np.max(np.abs(got["body_pos"] - clip.body_pos[5])) < 1e-5
    finally:
        rx.close()
    with pytest.raises(bodyhand.BodyhandError, match="expected"):
        sender.send(np.zeros((21, 3)), clip.body_quat[0], clip.hand_keypoints[0], clip.wrist_quat[0])
    with pytest.raises(bodyhand.BodyhandError, match="not a host:port"):
        bodyhand.teleop.Sender("nowhere")
