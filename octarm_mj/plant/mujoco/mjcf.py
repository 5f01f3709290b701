"""MJCF generator: the OctArm as a discretized extensible backbone (the "hardware").

World axes: the paper's X is world +x, the paper's Z is world +y, psi is the yaw about
world +z; the arm's base is at ``BASE`` = (0, 0, ARM_HEIGHT) pointing along +x, so the arm
moves in a horizontal plane and gravity (-z) is orthogonal to it, as in the paper's set-up.

Discretization of section i (derivation and convergence in docs/model.md): N hinge
points at material fractions (n + 1/2)/N joined by straight links (a half link, N - 1
full links, a half link). Body ``s{i}_j{n}`` sits at hinge n with a slide along its
incoming link and a hinge about z; ``s{i}_end`` (``tip`` for the last) has a slide only.
Spring and damper constants store exactly the analytic energies on constant-curvature
shapes: hinge N EI / L0, full slide N K_a, half slide 2N K_a (dampers alike: N b, N a,
2N a). Mass: m_i (1 - eps)/N at each hinge point (the midpoint rule) and eps m_i at the
section's end body, eps = EPS_END / N^2; rotational inertia (r^2/4 per unit mass) split
half-and-half between the links at each hinge. Positions, energies and inertia then
converge to the analytic model as O(1/N^2).

Actuation: a section's chambers apply a uniform bending moment m_i and axial force f_i.
Fixed tendon ``bend{i}`` sums the section's hinge angles (length = theta_i) and ``ext{i}``
its slides (length = s_i - L0_i); a motor on each. Virtual work on constant-curvature
shapes: m dtheta + f ds = (f + m k) ds + (m s) dk, so tau_s = f + m k and tau_k = m s
(:func:`octarm_mj.plant.mujoco.hardware.ctrl_from_tau` inverts it).

Limits: hinge angles |phi| <= k_max L_max / N; slides within the length limits
(min_length, max_length) shared as the extension is; per section, the tendon ``ext{i}``
within the length limits and two curvature tendons for |k_i| <= k_max
(:mod:`.limits`); motors limited to ``MOMENT_LIMIT`` [N m] and
``FORCE_LIMIT`` [N] (assumed actuator capacities). MuJoCo's limits are soft constraints;
by default they are as stiff as the physics step allows (time constant two steps,
impedance ``limits.LIMIT_SOLIMP``): measured in docs/model.md, "Limits". The arm's geoms do not
collide with each other (contype/conaffinity), only with objects of the scene.

Run ``python -m octarm_mj.mjcf`` to (re)write ``models/octarm.xml`` and
``models/scene_grasp.xml``.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np

from octarm_mj.model.params import ArmParams

from .limits import curvature_tendons, length_range, limit_attributes
from .scene import _SCENE_ASSETS, ARM_HEIGHT, TABLE_TOP, Cylinder, _f, _goal_marker, _scene_body  # noqa: F401

__all__ = [
    "DAMPING_FLOOR",
    "DEFAULT_SEGMENTS",
    "check_damping",
    "Cylinder",
    "build_mjcf",
    "write_models",
    "ARM_HEIGHT",
    "FORCE_LIMIT",
    "MOMENT_LIMIT",
]

DEFAULT_SEGMENTS = 10
EPS_END = 0.5  # end-body mass fraction times N^2
FORCE_LIMIT = (200.0, 150.0, 100.0)  # [N] axial force capacity per section (assumed)
MOMENT_LIMIT = (10.0, 6.0, 4.0)  # [N m] bending moment capacity per section (assumed)
TIMESTEP = 1e-3  # [s] default physics step


#: The MuJoCo arm's smallest accepted damping, as fractions of ``ArmParams()``'s per
#: section: (axial, bending). Below them its fastest modes (the light section-end bodies
#: between two stiff half slides, about 2300 rad/s at N = 10) are left undamped at the
#: 1 ms step and the simulation blows up within milliseconds (measured for N = 5 to 40 in
#: the closed-loop tip scenario: at N = 20 it does from 1 % axial or 0.3 % bending,
#: while 3 % and 1 % never did). The limits hold the numerics; they do not make every
#: damping a good plant (docs/model.md).
DAMPING_FLOOR = (0.03, 0.01)


def check_damping(params: ArmParams) -> None:
    """Raise ValueError, naming the section, the value and the limit, if a section's
    damping is below :data:`DAMPING_FLOOR` x the default."""
    d = ArmParams()
    for name, fr, unit in (
        ("axial_damping", DAMPING_FLOOR[0], "N s/m"),
        ("bending_damping", DAMPING_FLOOR[1], "N m s"),
    ):
        for i, (v, v0) in enumerate(zip(getattr(params, name), getattr(d, name), strict=True)):
            if v < fr * v0:
                raise ValueError(
                    f"{name} of section {i + 1} is {v:g} {unit}; the MuJoCo arm needs >= {fr * v0:g} "
                    f"{unit} ({100 * fr:g} % of the default) or it blows up at the 1 ms step"
                )


def collision_radius(params: ArmParams, arc: float) -> float:
    """Radius [m] of the arm's collision capsules at rest arc length ``arc`` [m] from the
    base: linear from the base radius to 0.8 times the tip section's radius."""
    total = sum(params.rest_length)
    r0, r1 = params.radius[0], params.radius[2] * 0.8
    return r0 + (r1 - r0) * min(max(arc, 0.0), total) / total


def _arm_body(p: ArmParams, n_seg: int, ind: str) -> tuple[str, list[list[str]], list[list[str]]]:
    """Nested bodies of the arm; returns (xml, hinge names per section, slide names)."""
    hinges: list[list[str]] = [[], [], []]
    slides: list[list[str]] = [[], [], []]
    lines: list[str] = []
    r_base = p.radius[0]
    arc0 = 0.0
    lines.append(f'{ind}<body name="base" pos="0 0 {_f(ARM_HEIGHT)}" childclass="octarm">')
    lines.append(
        f'{ind}  <geom class="visual" type="cylinder" size="{_f(1.3 * r_base)} 0.02" '
        f'pos="-0.02 0 0" euler="0 90 0" rgba="0.25 0.25 0.3 1"/>'
    )
    depth = 1
    for i in range(3):
        for n in range(n_seg):
            sl, hg = _segment(p, i, n, n_seg, ind + "  " * depth, arc0, lines)
            slides[i].append(sl)
            hinges[i].append(hg)
            depth += 1
        slides[i].append(_section_end(p, i, n_seg, ind + "  " * depth, arc0, lines))
        depth += 1
        arc0 += p.rest_length[i]
    for d in range(depth - 1, -1, -1):
        lines.append(ind + "  " * d + "</body>")
    return "\n".join(lines), hinges, slides


def _segment(
    p: ArmParams, i: int, n: int, n_seg: int, pad: str, arc0: float, lines: list[str]
) -> tuple[str, str]:
    """Segment n of section i (its slide, hinge, inertia and capsules) opened into
    ``lines`` at indent ``pad``; ``arc0`` the section's start along the arm [m]. Returns
    the slide's and the hinge's names."""
    L0 = p.rest_length[i]
    l0 = L0 / n_seg
    eps = EPS_END / n_seg**2
    rho = p.radius[i] ** 2 / 4.0
    kh = n_seg * p.bending_stiffness[i] / L0
    bh = n_seg * p.bending_damping[i]
    phi_max = p.max_curvature[i] * p.max_length[i] / n_seg
    dlo = (p.min_length[i] - L0) / n_seg
    dhi = (p.max_length[i] - L0) / n_seg
    half = n == 0
    ks = (2 if half else 1) * n_seg * p.axial_stiffness[i]
    cs = (2 if half else 1) * n_seg * p.axial_damping[i]
    lo, hi = (dlo / 2, dhi / 2) if half else (dlo, dhi)
    pos = l0 / 2 if half else l0
    mm = p.mass[i] * (1 - eps) / n_seg
    # Rotational inertia of the cross-section at hinge n, split half-and-half between the
    # links on either side (its tangent is their mean): this body carries its own
    # outgoing half and the incoming half of hinge n + 1.
    rot = 0.5 * mm * rho * (2.0 if n < n_seg - 1 else 1.0)
    name = f"s{i + 1}_j{n}"
    sl, hg = f"{name}_slide", f"{name}_hinge"
    rad = collision_radius(p, arc0 + (n + 0.5) * l0)
    seg_len = l0 / 2 if n == n_seg - 1 else l0
    # Collision capsule from this hinge to the next, long enough to cover the link at
    # maximum extension (consecutive capsules overlap; no self-contact).
    cap = seg_len * p.max_length[i] / L0
    lines += [
        f'{pad}<body name="{name}" pos="{_f(pos)} 0 0">',
        f'{pad}  <joint name="{sl}" class="slide" stiffness="{_f(ks)}" damping="{_f(cs)}" '
        f'range="{_f(lo)} {_f(hi)}"/>',
        f'{pad}  <joint name="{hg}" class="hinge" stiffness="{_f(kh)}" damping="{_f(bh)}" '
        f'range="{_f(-phi_max)} {_f(phi_max)}"/>',
        f'{pad}  <inertial pos="0 0 0" mass="{_f(mm)}" diaginertia="{_f(rot)} {_f(rot)} {_f(rot)}"/>',
        f'{pad}  <geom class="collision" type="capsule" size="{_f(rad)}" '
        f'fromto="0 0 0 {_f(cap)} 0 0" name="{name}_col"/>',
        f'{pad}  <geom class="visual" type="capsule" size="{_f(rad)}" '
        f'fromto="0 0 0 {_f(cap)} 0 0" material="sec{i + 1}"/>',
    ]
    return sl, hg


def _section_end(p: ArmParams, i: int, n_seg: int, pad: str, arc0: float, lines: list[str]) -> str:
    """Section i's end body (the slide for its last half link) opened into ``lines``;
    returns the slide's name."""
    L0 = p.rest_length[i]
    eps = EPS_END / n_seg**2
    dlo = (p.min_length[i] - L0) / n_seg
    dhi = (p.max_length[i] - L0) / n_seg
    ename = "tip" if i == 2 else f"s{i + 1}_end"
    sl = f"s{i + 1}_end_slide"
    me = p.mass[i] * eps
    # The end body turns with the section's last link, which is also the incoming link of
    # the next section's first hinge: it carries that cross-section's incoming half.
    rot_e = me * (p.radius[i] ** 2 / 4.0)
    if i < 2:
        rot_e += 0.5 * p.mass[i + 1] * (1 - eps) / n_seg * p.radius[i + 1] ** 2 / 4.0
    rad = collision_radius(p, arc0 + L0)
    lines += [
        f'{pad}<body name="{ename}" pos="{_f(L0 / n_seg / 2)} 0 0">',
        f'{pad}  <joint name="{sl}" class="slide" stiffness="{_f(2 * n_seg * p.axial_stiffness[i])}" '
        f'damping="{_f(2 * n_seg * p.axial_damping[i])}" range="{_f(dlo / 2)} {_f(dhi / 2)}"/>',
        f'{pad}  <inertial pos="0 0 0" mass="{_f(me)}" diaginertia="{_f(rot_e)} {_f(rot_e)} {_f(rot_e)}"/>',
        f'{pad}  <site name="{ename}_site" size="0.005"/>',
    ]
    if i == 2:
        lines.append(f'{pad}  <geom class="collision" type="sphere" size="{_f(rad)}" name="tip_col"/>')
        lines.append(f'{pad}  <geom class="visual" type="sphere" size="{_f(rad)}" material="sec3"/>')
    else:
        lines.append(
            f'{pad}  <geom class="visual" type="cylinder" size="{_f(rad * 1.15)} 0.006" '
            f'euler="0 90 0" rgba="0.2 0.2 0.2 1"/>'
        )
    return sl


def _arm_parts(p: ArmParams, n_seg: int, timestep: float, limit_timeconst: float | None) -> dict[str, str]:
    body, hinges, slides = _arm_body(p, n_seg, "    ")
    tendons, acts, sensors = [], [], []
    for i in range(3):
        tendons.append(f'    <fixed name="bend{i + 1}">')
        tendons += [f'      <joint joint="{h}" coef="1"/>' for h in hinges[i]]
        tendons.append("    </fixed>")
        tendons.append(f'    <fixed name="ext{i + 1}" class="limit" range="{length_range(p, i)}">')
        tendons += [f'      <joint joint="{s}" coef="1"/>' for s in slides[i]]
        tendons.append("    </fixed>")
        tendons += curvature_tendons(p, i, hinges[i], slides[i])
    for i in range(3):
        fl = FORCE_LIMIT[i]
        acts.append(f'    <motor name="force{i + 1}" tendon="ext{i + 1}" ctrlrange="{_f(-fl)} {_f(fl)}"/>')
    for i in range(3):
        ml = MOMENT_LIMIT[i]
        acts.append(f'    <motor name="moment{i + 1}" tendon="bend{i + 1}" ctrlrange="{_f(-ml)} {_f(ml)}"/>')
    for i in range(3):
        sensors.append(f'    <tendonpos name="theta{i + 1}" tendon="bend{i + 1}"/>')
        sensors.append(f'    <tendonpos name="delta{i + 1}" tendon="ext{i + 1}"/>')
    sensors.append('    <framepos name="tip_pos" objtype="site" objname="tip_site"/>')
    sol = limit_attributes(timestep, limit_timeconst)
    defaults = f"""  <default>
    <default class="limit">
      <tendon limited="true" {sol}/>
    </default>
    <default class="octarm">
      <joint armature="0" limited="true" {sol}/>
      <default class="slide">
        <joint type="slide" axis="1 0 0"/>
      </default>
      <default class="hinge">
        <joint type="hinge" axis="0 0 1"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1" mass="0"/>
      </default>
      <default class="collision">
        <geom contype="2" conaffinity="0" group="3" mass="0" friction="0.8 0.01 0.001"
              solref="0.004 1" solimp="0.95 0.99 0.0005" rgba="0.8 0.3 0.3 0.3"/>
      </default>
    </default>
  </default>"""
    assets = """  <asset>
    <material name="sec1" rgba="0.80 0.45 0.25 1" specular="0.3" shininess="0.3"/>
    <material name="sec2" rgba="0.85 0.55 0.30 1" specular="0.3" shininess="0.3"/>
    <material name="sec3" rgba="0.90 0.65 0.35 1" specular="0.3" shininess="0.3"/>
  </asset>"""
    return {
        "compiler": '  <compiler angle="radian" autolimits="true"/>',
        # In-plane gravity (the paper's X, Z = world x, y) plus the table's -z, which the
        # planar arm's joints do not feel.
        "option": f'  <option timestep="{_f(timestep)}" integrator="implicitfast" '
        f'gravity="{_f(p.gravity[0])} {_f(p.gravity[1])} -9.81"/>',
        "defaults": defaults,
        "assets": assets,
        "body": body,
        "tendon": "  <tendon>\n" + "\n".join(tendons) + "\n  </tendon>",
        "actuator": "  <actuator>\n" + "\n".join(acts) + "\n  </actuator>",
        "sensor": "  <sensor>\n" + "\n".join(sensors) + "\n  </sensor>",
    }


def _home_key(p: ArmParams, n_seg: int, cyl: Cylinder | None) -> str:
    # Home: straight arm at rest (all arm joints 0); the cylinder where it stands.
    nq_arm = 3 * (2 * n_seg + 1)
    q = ["0"] * nq_arm
    if cyl is not None:
        q += [_f(cyl.pos[0]), _f(cyl.pos[1]), _f(TABLE_TOP + cyl.height / 2), "1", "0", "0", "0"]
    return f'  <keyframe>\n    <key name="home" qpos="{" ".join(q)}"/>\n  </keyframe>'


def build_mjcf(
    params: ArmParams | None = None,
    segments: int = DEFAULT_SEGMENTS,
    scene: str = "arm",
    *,
    cylinder: Cylinder | None = None,
    timestep: float = TIMESTEP,
    goal: tuple[float, float] | None = None,
    limit_timeconst: float | None = None,
) -> str:
    """MJCF text of the arm (``scene="arm"``) or the grasp scene (``scene="grasp"``).

    Args:
        params: the arm (default ``ArmParams()``); its damping must meet
            :func:`check_damping`.
        segments: N, segments per section (>= 1).
        scene: "arm" (the arm alone, as models/octarm.xml) or "grasp" (arm, table,
            cylinder, lights, cameras; self-contained).
        cylinder: the object of the grasp scene (default :class:`Cylinder`).
        timestep: physics step [s].
        goal: (x, y) [m] of a carry's goal, marked on the table (visual only).
        limit_timeconst: time constant [s] of the limits' soft constraints
            (``solreflimit``, damping ratio 1; >= 2 timesteps; None: 2 timesteps, the
            stiffest the step allows; MuJoCo's own default is 0.02 s).

    Returns:
        A complete MJCF document.
    """
    p = params if params is not None else ArmParams()
    _check_build(p, segments, scene, timestep, limit_timeconst)
    n = int(segments)
    parts = _arm_parts(p, n, float(timestep), limit_timeconst)
    head = [parts["compiler"], parts["option"], parts["defaults"], parts["assets"]]
    tail = [parts["tendon"], parts["actuator"], parts["sensor"]]
    if scene == "arm":
        body = ["  <worldbody>", parts["body"], "  </worldbody>"]
        return "\n".join(
            [f'<mujoco model="octarm_N{n}">', *head, *body, *tail, _home_key(p, n, None), "</mujoco>", ""]
        )
    cyl = cylinder if cylinder is not None else Cylinder()
    # The arm first, so that its joints come first in qpos (the cylinder's after).
    body = [
        "  <worldbody>",
        parts["body"],
        _scene_body(cyl),
        *([_goal_marker(goal)] if goal is not None else []),
    ]
    body.append("  </worldbody>")
    model = f'<mujoco model="octarm_grasp_N{n}">'
    return "\n".join([model, *head, _SCENE_ASSETS, *body, *tail, _home_key(p, n, cyl), "</mujoco>", ""])


def _check_build(p: Any, segments: Any, scene: Any, timestep: Any, limit_timeconst: Any) -> None:
    """ValueError naming the first bad argument of :func:`build_mjcf`."""
    if not isinstance(p, ArmParams):
        raise ValueError(f"params must be an ArmParams, got {type(p).__name__}")
    check_damping(p)
    if isinstance(segments, bool) or not isinstance(segments, (int, np.integer)) or segments < 1:
        raise ValueError(f"segments must be an integer >= 1, got {segments!r}")
    if scene not in ("arm", "grasp"):
        raise ValueError(f"scene must be 'arm' or 'grasp', got {scene!r}")
    if not (isinstance(timestep, (int, float)) and 0 < timestep <= 0.01):
        raise ValueError(f"timestep must be in (0, 0.01] s, got {timestep!r}")
    if limit_timeconst is not None and not (
        isinstance(limit_timeconst, (int, float)) and 2 * timestep <= limit_timeconst <= 1.0
    ):
        raise ValueError(f"limit_timeconst must be in [2 timesteps, 1] s, got {limit_timeconst!r}")


def write_models(
    out_dir: str = "models", *, params: ArmParams | None = None, segments: int = DEFAULT_SEGMENTS
) -> list[str]:
    """Write ``octarm.xml`` (the arm) and ``scene_grasp.xml`` (includes the arm)."""
    p = params if params is not None else ArmParams()
    os.makedirs(out_dir, exist_ok=True)
    arm = build_mjcf(p, segments, "arm")
    cyl = Cylinder()
    scene = "\n".join(
        [
            '<mujoco model="octarm_scene_grasp">',
            '  <include file="octarm.xml"/>',
            _SCENE_ASSETS,
            "  <worldbody>",
            _scene_body(cyl),
            "  </worldbody>",
            "</mujoco>",
            "",
        ]
    )
    files = []
    for name, text in (("octarm.xml", arm), ("scene_grasp.xml", scene)):
        path = os.path.join(out_dir, name)
        with open(path, "w") as f:
            f.write(f"<!-- Generated by `python -m octarm_mj.mjcf` (N = {segments}); do not edit. -->\n")
            f.write(text)
        files.append(path)
    return files


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m octarm_mj.mjcf", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="models", help="output folder (default models/)")
    ap.add_argument("--segments", type=int, default=DEFAULT_SEGMENTS, help="segments per section")
    a = ap.parse_args(argv)
    if a.segments < 1:
        ap.error(f"--segments must be >= 1, got {a.segments}")
    for f in write_models(a.out, segments=a.segments):
        print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
