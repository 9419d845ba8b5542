"""bodyhand from Python: motion files in, robot motion out, numpy arrays throughout.

    clip = bodyhand.load_motion("walk.bvh")
    robot = bodyhand.Robot("assets/robots/ao29/ao29.toml")
    cal = bodyhand.calibrate(robot, "assets/calibration/ao29_pairs.json", "triaxial")
    out = bodyhand.Retargeter(robot, cal).retarget(clip)      # out.qpos: (T, nq)
    hand = bodyhand.HandRetargeter(robot, "right")
    q = hand.retarget(keypoints)                              # (21, 3) -> (16,)

Relative paths (profiles, configs, rig mappings) resolve against the working directory,
as they do for the `bodyhand` command. Errors are ``bodyhand.BodyhandError`` with the
message the command prints.
"""

import ctypes as _ctypes
import importlib.util as _ilu
import os as _os

_MUJOCO_SONAME = "libmujoco.so.3.17.0"


def _load_mujoco():
    # The extension needs libmujoco.so.3.17.0; once a library of that soname is loaded the
    # dynamic loader uses it. From the source tree the extension's rpath finds
    # third_party/mujoco; an installed wheel takes the mujoco wheel's copy (the same file
    # `cargo xtask setup` unpacks), or the one $BODYHAND_MUJOCO_LIB names.
    explicit = _os.environ.get("BODYHAND_MUJOCO_LIB")
    candidates = []
    if explicit:
        candidates.append(_os.path.join(explicit, _MUJOCO_SONAME) if _os.path.isdir(explicit) else explicit)
    spec = _ilu.find_spec("mujoco")
    if spec is not None and spec.submodule_search_locations:
        candidates += [_os.path.join(d, _MUJOCO_SONAME) for d in spec.submodule_search_locations]
    for path in candidates:
        if _os.path.isfile(path):
            _ctypes.CDLL(path, mode=_ctypes.RTLD_GLOBAL)
            return path
    return None


MUJOCO_LIBRARY = _load_mujoco()

from ._bodyhand import (  # noqa: E402
    BodyhandError,
    Calibration,
    Clip,
    HandRetargeter,
    Policy,
    Retargeter,
    RetargetResult,
    Robot,
    calibrate,
    load_motion,
)
from . import envs, teleop  # noqa: E402

__all__ = [
    "BodyhandError",
    "Calibration",
    "Clip",
    "HandRetargeter",
    "Policy",
    "Retargeter",
    "RetargetResult",
    "Robot",
    "calibrate",
    "envs",
    "load_motion",
    "teleop",
]
