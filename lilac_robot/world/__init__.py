"""The simulated world: MuJoCo scene, the five tasks and their success checks, rendering.

MuJoCo picks its offscreen OpenGL backend when it is first imported, so the choice is made here,
before any module of this package imports mujoco: `MUJOCO_GL` as the user set it, else EGL when
an EGL library is installed, else OSMesa (software rendering).
"""

import ctypes.util
import os

if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "osmesa"
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
