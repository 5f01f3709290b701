"""The offscreen GL backend, chosen before mujoco is first imported.

Offscreen rendering needs its GL backend chosen before mujoco is first imported. An
invalid MUJOCO_GL would make ``import mujoco`` itself fail (even for --help or a run
without video): it is remembered here (:data:`INVALID_MUJOCO_GL`), rendering is disabled
for this process, and a run that asks for a video is refused with a line naming the value.
The package imports this module first.
"""

import os as _os

__all__ = ["INVALID_MUJOCO_GL"]

_GL_VALUES = ("egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1", "")
_GL_OFF = ("disable", "disabled", "off", "false", "0")
_gl = _os.environ.get("MUJOCO_GL")
INVALID_MUJOCO_GL: str | None = None
if _gl is not None and _gl.lower().strip() not in _GL_VALUES + _GL_OFF:
    INVALID_MUJOCO_GL = _gl
    _os.environ["MUJOCO_GL"] = "disable"
_os.environ.setdefault("MUJOCO_GL", "egl")
