"""The parts of an episode's configuration, each a frozen dataclass that validates itself.

:class:`~octarm_mj.scenarios.config.EpisodeConfig` is made of these: the timing
(:class:`TimingSpec`), the true arm (:class:`PlantSpec`), the controller's model errors
(:class:`ModelErrors`), the controller and its gains (:class:`ControllerSpec`), the sensor
noise (:class:`NoiseSpec`), the object (:class:`ObjectSpec`) and the goal
(:class:`GoalSpec`). Each checks what it can alone (types, signs, ranges, pairs given
together) and names the bad field by its place in the configuration (``timing.duration``);
what depends on the scenario is checked by the configuration and by the scenario's own
``check``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from octarm_mj.model.params import ArmParams

__all__ = [
    "MAX_CONTROL_HZ",
    "MAX_DELAY_S",
    "MAX_DURATION_S",
    "MAX_SEGMENTS",
    "ControllerSpec",
    "GoalSpec",
    "ModelErrors",
    "NoiseSpec",
    "ObjectSpec",
    "PlantSpec",
    "TimingSpec",
]

MAX_DURATION_S = 3600.0
MAX_DELAY_S = 1.0
MAX_CONTROL_HZ = 10_000.0
MAX_SEGMENTS = 100  # MuJoCo refuses the nesting of the chain near N = 200
OBJECT_RADIUS_M = (0.005, 0.06)  # the tip section cannot wrap a larger one within its curvature limit
MAX_OFFSET_M = 0.2  # the object's perception offset the approach's workspace allows


def number(where: str, v: Any, *, optional: bool = False, sign: str = "") -> float | None:
    """``v`` as a float, or ValueError naming ``where``: None passes where ``optional``;
    ``sign`` "+" needs > 0, "0+" needs >= 0, "" any sign."""
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"{where} must be a finite number, got {v!r}")
    if sign == "+" and v <= 0:
        raise ValueError(f"{where} must be > 0, got {v!r}")
    if sign == "0+" and v < 0:
        raise ValueError(f"{where} must be >= 0, got {v!r}")
    return float(v)


def _set_numbers(spec: Any, prefix: str, rules: dict[str, tuple[bool, str]]) -> None:
    """Each field of ``rules`` (name -> (None allowed, sign)) through :func:`number`."""
    for name, (optional, sign) in rules.items():
        v = number(f"{prefix}.{name}", getattr(spec, name), optional=optional, sign=sign)
        object.__setattr__(spec, name, v)


def _pair(prefix: str, x: float | None, y: float | None) -> None:
    if (x is None) != (y is None):
        raise ValueError(f"{prefix}.x and {prefix}.y must be given together")


def _below(where: str, v: float | None, hi: float, unit: str) -> None:
    if v is not None and v > hi:
        raise ValueError(f"{where}={v:g} {unit} is above its limit {hi:g} {unit}")


@dataclass(frozen=True)
class TimingSpec:
    """When things happen.

    Attributes:
        duration: simulated time [s] (None: the scenario's default).
        switch_at: time [s] of a timed switch to the grasping mode (None: the scenario's
            default: on contact for grasp, 20 s for paper).
        control_hz: control rate [Hz] (the MuJoCo timestep is min(1 ms, its period));
            it divides 1000 Hz or exceeds it.
        actuator_delay_s: actuator delay [s] (rounded to whole control periods).
    """

    duration: float | None = None
    switch_at: float | None = None
    control_hz: float = 1000.0
    actuator_delay_s: float = 0.0

    def __post_init__(self) -> None:
        _set_numbers(
            self,
            "timing",
            {"duration": (True, "+"), "switch_at": (True, "+"), "control_hz": (False, "+"),
             "actuator_delay_s": (False, "0+")},
        )  # fmt: skip
        _below("timing.duration", self.duration, MAX_DURATION_S, "s")
        _below("timing.switch_at", self.switch_at, MAX_DURATION_S, "s")
        _below("timing.actuator_delay_s", self.actuator_delay_s, MAX_DELAY_S, "s")
        _below("timing.control_hz", self.control_hz, MAX_CONTROL_HZ, "Hz")
        if 1000.0 % self.control_hz > 1e-9 and self.control_hz < 1000.0:
            raise ValueError(f"timing.control_hz must divide 1000 Hz or exceed it, got {self.control_hz!r}")


@dataclass(frozen=True)
class PlantSpec:
    """The true arm.

    Attributes:
        arm: its parameters (an :class:`~octarm_mj.model.params.ArmParams`).
        segments: MuJoCo segments per section N (1 to :data:`MAX_SEGMENTS`).
        joint_limit_timeconst: time constant [s] of the MuJoCo arm's length and
            curvature limits (their ``solreflimit``; in [0.002, 1]; None: two physics
            steps, the stiffest the step allows; 0.02 is MuJoCo's own default). The
            limits are soft constraints: a large force pushes a section past them, more
            so the larger this is.
    """

    arm: ArmParams = field(default_factory=ArmParams)
    segments: int = 10
    joint_limit_timeconst: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.arm, ArmParams):
            raise ValueError(f"plant.arm must be an ArmParams, got {type(self.arm).__name__}")
        n = self.segments
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ValueError(f"plant.segments must be an integer >= 1, got {n!r}")
        if n > MAX_SEGMENTS:
            raise ValueError(f"plant.segments={n} is above its limit {MAX_SEGMENTS}")
        _set_numbers(self, "plant", {"joint_limit_timeconst": (True, "+")})
        jl = self.joint_limit_timeconst
        if jl is not None and not 0.002 <= jl <= 1.0:
            raise ValueError(f"plant.joint_limit_timeconst must be in [0.002, 1] s, got {jl:g}")


def _triple(where: str, v: Any) -> tuple[float, float, float]:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = (v, v, v)
    try:
        t = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f"{where} must be a number or 3 numbers, got {v!r}") from None
    if len(t) != 3 or not all(math.isfinite(x) and x > 0 for x in t):
        raise ValueError(f"{where} must be 3 positive numbers, got {v!r}")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class ModelErrors:
    """The controller's model = the plant scaled per section (base first) by these
    factors [-]: mass, bending stiffness EI, axial stiffness, and both dampings. A number
    stands for the same factor on all three sections."""

    mass: tuple = (1.0, 1.0, 1.0)
    bending: tuple = (1.0, 1.0, 1.0)
    axial: tuple = (1.0, 1.0, 1.0)
    damping: tuple = (1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("mass", "bending", "axial", "damping"):
            object.__setattr__(self, name, _triple(f"model.{name}", getattr(self, name)))

    def apply(self, plant: ArmParams) -> ArmParams:
        """The controller's model of ``plant``."""
        d = self.damping
        return plant.scaled(
            mass=self.mass, bending_stiffness=self.bending, axial_stiffness=self.axial,
            bending_damping=d, axial_damping=d,
        )  # fmt: skip


@dataclass(frozen=True)
class ControllerSpec:
    """The controller: the paper's gains and the additions to its law.

    Attributes:
        kp, kv, kn: gains [1/s^2, 1/s, 1/s] (None: the scenario's defaults).
        observer_gain: bandwidth K_O [1/s] of the momentum disturbance observer
            (:mod:`octarm_mj.control.observer`; 0 = off, the paper's law); below twice the
            control rate (checked with the timing).
        adaptation: online stiffness identification (:mod:`octarm_mj.control.adaptation`):
            True, False, or None for the scenario's default.
    """

    kp: float | None = None
    kv: float | None = None
    kn: float | None = None
    observer_gain: float = 0.0
    adaptation: bool | None = None

    def __post_init__(self) -> None:
        _set_numbers(
            self, "controller",
            {"kp": (True, "+"), "kv": (True, "0+"), "kn": (True, "0+"), "observer_gain": (False, "0+")},
        )  # fmt: skip
        if self.adaptation is not None and not isinstance(self.adaptation, bool):
            raise ValueError(f"controller.adaptation must be true, false or none, got {self.adaptation!r}")

    def observer(self) -> Any:
        """The :class:`~octarm_mj.control.observer.ObserverGains`, or None (off)."""
        from octarm_mj.control.observer import ObserverGains

        return ObserverGains(self.observer_gain) if self.observer_gain > 0 else None


@dataclass(frozen=True)
class NoiseSpec:
    """The sensors' noise: SNR [dB] (> 0) of the measured configuration, or None for none."""

    snr_db: float | None = 60.0

    def __post_init__(self) -> None:
        _set_numbers(self, "noise", {"snr_db": (True, "+")})


@dataclass(frozen=True)
class ObjectSpec:
    """The object on the table (an upright cylinder).

    Attributes:
        x, y: its centre [m] (world frame = paper X, Z; both or neither). Given, the grasp
            is planned for it (:mod:`octarm_mj.planning.planner`, which also bounds it);
            None: the demonstration placement, designed around one touching configuration
            (:mod:`octarm_mj.scenarios.grasp.design`).
        radius [m] (in [0.005, 0.06]), mass [kg] and friction [-] (with the table) in the
            planner's supported ranges (``MASS_RANGE``, ``FRICTION_RANGE``), placed or not.
        dx, dy: its true offset [m] from where the grasp is planned or designed (a
            perception error; |offset| <= 0.2 m).
    """

    x: float | None = None
    y: float | None = None
    radius: float = 0.035
    mass: float = 0.10
    friction: float = 0.5
    dx: float = 0.0
    dy: float = 0.0

    def __post_init__(self) -> None:
        _set_numbers(
            self, "object",
            {"x": (True, ""), "y": (True, ""), "radius": (False, "+"), "mass": (False, "+"),
             "friction": (False, "+"), "dx": (False, ""), "dy": (False, "")},
        )  # fmt: skip
        from octarm_mj.planning.objects import check_supported

        for name in ("mass", "friction"):  # (the radius: below; a placed object's, the planner's)
            check_supported(name, getattr(self, name), f"object.{name}")
        lo, hi = OBJECT_RADIUS_M
        if not lo <= self.radius <= hi:
            raise ValueError(
                f"object.radius={self.radius} m is outside [{lo}, {hi}] m "
                "(the tip section cannot wrap a larger one within its curvature limit)"
            )
        _pair("object", self.x, self.y)
        if math.hypot(self.dx, self.dy) > MAX_OFFSET_M:
            raise ValueError(
                f"object.dx, object.dy = ({self.dx}, {self.dy}) m "
                f"puts it outside the workspace of the approach (|offset| <= {MAX_OFFSET_M} m)"
            )
        if self.placed:
            from octarm_mj.planning.objects import GraspObject

            GraspObject(self.x, self.y, self.radius, self.mass, self.friction)  # type: ignore[arg-type]

    @property
    def placed(self) -> bool:
        """Whether a placement (x, y) is given."""
        return self.x is not None


@dataclass(frozen=True)
class GoalSpec:
    """Where a scenario with a goal (the carry) puts the object: x, y [m] (both or
    neither; None: the scenario's default)."""

    x: float | None = None
    y: float | None = None

    def __post_init__(self) -> None:
        _set_numbers(self, "goal", {"x": (True, ""), "y": (True, "")})
        _pair("goal", self.x, self.y)

    @property
    def given(self) -> bool:
        """Whether a goal is given."""
        return self.x is not None
