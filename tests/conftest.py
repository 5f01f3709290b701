"""Imported first by pytest: octarm_mj chooses the offscreen GL backend (MUJOCO_GL, EGL by
default) before any test module imports mujoco, so in-process rendering works."""

import octarm_mj  # noqa: F401
