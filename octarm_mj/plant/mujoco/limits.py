"""The MuJoCo arm's length and curvature limits, as MJCF.

Per section i: every slide within its share of the length limits (in the segments'
joints), the tendon ``ext{i}`` (the sum of the slides, s_i - L0_i) within
[min_length - L0, max_length - L0], and two tendons for |k_i| <= max_curvature
(:func:`curvature_tendons`). MuJoCo's limits are soft constraints whose stiffness scales
with the effective mass behind them, and the arm's distal bodies are light; by default
they are as stiff as the physics step allows: time constant two steps (MuJoCo's
``refsafe`` floor), impedance :data:`LIMIT_SOLIMP`. How far a section's largest motor
drives it past them is measured in docs/model.md, "Limits".
"""

from __future__ import annotations

from octarm_mj.model.params import ArmParams

from .scene import _f

__all__ = ["LIMIT_SOLIMP", "curvature_tendons", "length_range", "limit_attributes"]

#: Impedance of the limits' constraints (MuJoCo's ``solimp``: d from 0.99 at the limit to
#: 0.9999 within 1 mm past it): with the time constant at two physics steps, the stiffest
#: the 1 ms step allows, a section driven by its largest motor comes to rest within
#: 0.2-2.8 % of a limit (docs/model.md, "Limits").
LIMIT_SOLIMP = "0.99 0.9999 0.001"


def limit_attributes(timestep: float, limit_timeconst: float | None) -> str:
    """``solreflimit`` and ``solimplimit`` of every limit: time constant ``limit_timeconst``
    [s] (None: two ``timestep`` [s]) at damping ratio 1, impedance :data:`LIMIT_SOLIMP`."""
    tc = 2.0 * timestep if limit_timeconst is None else limit_timeconst
    return f'solreflimit="{_f(tc)} 1" solimplimit="{LIMIT_SOLIMP}"'


def length_range(p: ArmParams, i: int) -> str:
    """Range [m] of section i's extension tendon (s_i - L0_i) as MJCF text."""
    L0 = p.rest_length[i]
    return f"{_f(p.min_length[i] - L0)} {_f(p.max_length[i] - L0)}"


def curvature_tendons(p: ArmParams, i: int, hinges: list[str], slides: list[str]) -> list[str]:
    """Section i's curvature limit |k_i| <= k_max as two limited fixed tendons.

    With theta_i the sum of the section's hinge angles and delta_i = s_i - L0_i the sum of
    its slides, |theta_i| <= k_max s_i is linear in the joints: ``curv{i}_pos`` = theta_i -
    k_max delta_i <= k_max L0_i and ``curv{i}_neg`` = theta_i + k_max delta_i >= -k_max L0_i.
    The far ends of the ranges cannot be reached (|theta_i| <= k_max L_max by the hinges).
    """
    k, L0 = p.max_curvature[i], p.rest_length[i]
    far = _f(4.0 * k * p.max_length[i])
    out = []
    for sign, tag, rng in ((1, "pos", f"-{far} {_f(k * L0)}"), (-1, "neg", f"{_f(-k * L0)} {far}")):
        out.append(f'    <fixed name="curv{i + 1}_{tag}" class="limit" range="{rng}">')
        out += [f'      <joint joint="{h}" coef="1"/>' for h in hinges]
        out += [f'      <joint joint="{s}" coef="{_f(-sign * k)}"/>' for s in slides]
        out.append("    </fixed>")
    return out
