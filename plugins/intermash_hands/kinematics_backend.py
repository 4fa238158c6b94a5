"""pytorch-kinematics, imported without MuJoCo's OpenGL probe.

pytorch-kinematics imports MuJoCo (for its MJCF parser), and MuJoCo's import looks for an OpenGL library by
starting a Python subprocess (the ``glfw`` package's version check): about half a second in every process that
builds a hand (an evaluation job with two workers builds it three times), and, when Ctrl-C reaches the process
group during that check, a traceback from the subprocess. Hands never render through MuJoCo, so unless the user
chose a MuJoCo GL backend (``MUJOCO_GL``) or MuJoCo is already imported, it is imported here with OpenGL
disabled; the environment variable is restored afterwards. (MuJoCo's own renderer is then unavailable in this
process; set ``MUJOCO_GL`` before importing intermash to keep it.)
"""

from __future__ import annotations

import os
import sys


def _import():
    if "mujoco" in sys.modules or "MUJOCO_GL" in os.environ:
        import pytorch_kinematics

        return pytorch_kinematics
    os.environ["MUJOCO_GL"] = "disable"
    try:
        import pytorch_kinematics
    finally:
        os.environ.pop("MUJOCO_GL", None)
    return pytorch_kinematics


pk = _import()

from pytorch_kinematics import frame as pkf  # noqa: E402 - after the guarded import above
from pytorch_kinematics import transforms as tf  # noqa: E402

__all__ = ["pk", "pkf", "tf"]
