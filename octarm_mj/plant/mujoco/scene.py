"""The grasp scene around the arm: table, lights, cameras and the cylinder to grasp.

World axes as in :mod:`octarm_mj.plant.mujoco.mjcf`; the table top is at ``TABLE_TOP``, the arm's
plane at ``ARM_HEIGHT``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ARM_HEIGHT", "TABLE_TOP", "Cylinder"]

ARM_HEIGHT = 0.10  # [m] height of the arm's plane above the floor (table top at 0.05)
TABLE_TOP = 0.05  # [m]


def _f(x: float) -> str:
    return f"{x:.9g}"


@dataclass(frozen=True)
class Cylinder:
    """The object to grasp: a free cylinder standing on the table.

    Attributes:
        pos: (x, y) of its axis in world coordinates = paper (X, Z) [m].
        radius: [m]. height: [m]. mass: [kg]. friction: sliding friction with the table.
    """

    pos: tuple = (0.58, 0.20)
    radius: float = 0.04
    height: float = 0.12
    mass: float = 0.2
    friction: float = 0.5

    def __post_init__(self) -> None:
        for name in ("radius", "height", "mass", "friction"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"Cylinder.{name} must be > 0, got {v!r}")
        p = np.asarray(self.pos, dtype=float)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"Cylinder.pos must be 2 finite numbers, got {self.pos!r}")
        object.__setattr__(self, "pos", (float(p[0]), float(p[1])))


def _scene_body(cyl: Cylinder) -> str:
    cx, cy = cyl.pos
    hz = cyl.height / 2
    return f"""    <light name="key" pos="0.4 -0.6 1.6" dir="0 0.4 -1" diffuse="0.8 0.8 0.8" castshadow="true"/>
    <light name="fill" pos="0.4 0.8 1.2" dir="0 -0.4 -1" diffuse="0.3 0.3 0.3" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="1" conaffinity="1" pos="0 0 -0.7"/>
    <geom name="table" type="box" size="0.6 0.5 0.025" pos="0.45 0.1 {_f(TABLE_TOP - 0.025)}"
          material="table" contype="1" conaffinity="1" friction="{_f(cyl.friction)} 0.005 0.0001"/>
    <camera name="top" pos="0.42 0.12 1.25" xyaxes="1 0 0 0 1 0" fovy="50"/>
    <camera name="oblique" pos="0.45 -0.75 0.85" xyaxes="1 0 0 0 0.72 0.69" fovy="45"/>
    <body name="cylinder" pos="{_f(cx)} {_f(cy)} {_f(TABLE_TOP + hz)}">
      <freejoint name="cylinder_free"/>
      <geom name="cylinder_geom" type="cylinder" size="{_f(cyl.radius)} {_f(hz)}" mass="{_f(cyl.mass)}"
            contype="1" conaffinity="1" friction="{_f(cyl.friction)} 0.005 0.0001" material="object"/>
      <!-- The arm touches the cylinder's side through a coaxial capsule of the same radius
           (an analytic capsule-capsule contact: one contact per arm segment, fast). Its
           segment spans the cylinder's whole height, so that wherever the arm's plane
           meets the side the contact normal is horizontal: a squeeze cannot lift the
           cylinder off the table through the capsule's rounded end. -->
      <geom name="cylinder_grip" type="capsule" size="{_f(cyl.radius)} {_f(hz)}"
            mass="0" contype="0" conaffinity="2" group="3" friction="0.8 0.01 0.001"
            solref="0.004 1" solimp="0.95 0.99 0.0005" rgba="0.2 0.45 0.8 0.3"/>
      <site name="cylinder_site" size="0.005"/>
    </body>
    <!-- The table's extension toward -y (placements down to y = -0.6 m); a second box after
         everything else, so the first box and every geom id before it stay as they are. -->
    <geom name="table_ext" type="box" size="0.6 0.1 0.025" pos="0.45 -0.5 {_f(TABLE_TOP - 0.025)}"
          material="table" contype="1" conaffinity="1" friction="{_f(cyl.friction)} 0.005 0.0001"/>"""


_SCENE_ASSETS = """  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="4 4" reflectance="0.1"/>
    <material name="table" rgba="0.55 0.5 0.45 1"/>
    <material name="object" rgba="0.2 0.45 0.8 1"/>
  </asset>
  <visual>
    <global offwidth="1280" offheight="960"/>
    <quality shadowsize="2048"/>
  </visual>"""


def _goal_marker(goal: tuple[float, float]) -> str:
    """A thin green disc on the table at a carry's goal (no collisions, no mass)."""
    gx, gy = (float(v) for v in goal)
    return (
        f'    <geom name="goal" type="cylinder" size="0.012 0.0008" pos="{_f(gx)} {_f(gy)} {_f(TABLE_TOP + 0.0008)}" '
        'contype="0" conaffinity="0" group="1" rgba="0.1 0.8 0.2 1"/>'
    )
