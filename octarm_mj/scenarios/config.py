"""One episode's configuration: a validated frozen dataclass, saved and loaded as TOML.

Everything an episode depends on: scenario, seed, duration, gains, plant parameters, the
controller's model as per-section scale factors on the plant's (mass, bending and axial
stiffness, damping), plant segments N, sensor noise, control rate, actuator delay and the
cylinder. ``python -m octarm_mj.run --config FILE`` runs one; command-line options
override its fields; every run writes the configuration it used as ``config.toml``.
Scenario names and their defaults come from the registry, :mod:`octarm_mj.scenarios`;
:func:`octarm_mj.scenarios.run_episode` runs a configuration.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from octarm_mj.model.params import ArmParams
from octarm_mj.scenarios import info, names

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["EpisodeConfig", "load_config", "save_config"]

MAX_DURATION_S = 3600.0
MAX_DELAY_S = 1.0
MAX_CONTROL_HZ = 10_000.0
MAX_SEGMENTS = 100  # MuJoCo refuses the nesting of the chain near N = 200
MAX_LOG_BYTES = 4 * 2**30

_SCALES = ("model_mass_scale", "model_bending_scale", "model_axial_scale", "model_damping_scale")


def _triple(name: str, v: Any) -> tuple[float, float, float]:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = (v, v, v)
    try:
        t = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f"EpisodeConfig.{name} must be a number or 3 numbers, got {v!r}") from None
    if len(t) != 3 or not all(math.isfinite(x) and x > 0 for x in t):
        raise ValueError(f"EpisodeConfig.{name} must be 3 positive numbers, got {v!r}")
    return t  # type: ignore[return-value]


@dataclass(frozen=True)
class EpisodeConfig:
    """One episode.

    Attributes:
        scenario: a registered scenario (:func:`octarm_mj.scenarios.names`: "paper",
            "tip", "grasp"). seed: noise seed.
        duration: simulated time [s] (None: the scenario's default).
        switch_at: time [s] of a timed switch to the grasping mode (None: the
            scenario's default: on contact for grasp, 20 s for paper; not for tip).
        kp, kv, kn: gains (None: the scenario's defaults) [1/s^2, 1/s, 1/s].
        plant: the true arm's parameters (an :class:`ArmParams`).
        model_*_scale: the controller's model = plant scaled per section by these
            factors (mass, bending stiffness EI, axial stiffness, both dampings).
        segments: MuJoCo segments per section N (>= 1).
        snr_db: sensor SNR [dB] (> 0) or None for no noise.
        joint_limit_timeconst: time constant [s] of the MuJoCo arm's joint limits (their
            ``solreflimit``; in [0.002, 1]; None: MuJoCo's default, 0.02 s). The limits
            are soft constraints: a large force pushes a joint past its range, less so
            the smaller this is.
        control_hz: control rate [Hz] (the MuJoCo timestep is min(1 ms, its period)).
        actuator_delay_s: actuator delay [s] (rounded to whole control periods).
        object_x, object_y: the cylinder's centre on the table [m] (world frame = paper
            X, Z; both or neither). Given, the grasp is planned for it
            (:mod:`octarm_mj.planning.planner`); None: the demonstration placement, designed around
            one touching configuration (:mod:`octarm_mj.scenarios.grasp.design`).
        goal_x, goal_y: (carry) where to put the cylinder [m], 10-25 cm from it; None:
            the carry scenario's default object and goal.
        cylinder_dx, cylinder_dy: the cylinder's true offset [m] from where the grasp is
            planned or designed (a perception error).
        cylinder_radius [m], cylinder_mass [kg], cylinder_friction [-].
        observer_gain: bandwidth K_O [1/s] of the controller's momentum disturbance
            observer (:mod:`octarm_mj.control.observer`; 0 = off, the paper's law). It must be
            below 2 x control_hz.
        adaptation: online stiffness identification (:mod:`octarm_mj.control.adaptation`): True,
            False, or None for the scenario's default (the registry's: on for grasp, off
            for tip; the analytic paper scenario runs the paper's law only).
        grip_test: (grasp) after the hold test, ramp a push in each of 8 directions until
            the cylinder slips 1 cm (:mod:`octarm_mj.scenarios.grasp.hold`).
    """

    scenario: str = "grasp"
    seed: int = 0
    duration: float | None = None
    switch_at: float | None = None
    kp: float | None = None
    kv: float | None = None
    kn: float | None = None
    plant: ArmParams = field(default_factory=ArmParams)
    model_mass_scale: tuple = (1.0, 1.0, 1.0)
    model_bending_scale: tuple = (1.0, 1.0, 1.0)
    model_axial_scale: tuple = (1.0, 1.0, 1.0)
    model_damping_scale: tuple = (1.0, 1.0, 1.0)
    segments: int = 10
    snr_db: float | None = 60.0
    control_hz: float = 1000.0
    actuator_delay_s: float = 0.0
    joint_limit_timeconst: float | None = None
    object_x: float | None = None
    object_y: float | None = None
    goal_x: float | None = None
    goal_y: float | None = None
    cylinder_dx: float = 0.0
    cylinder_dy: float = 0.0
    cylinder_radius: float = 0.035
    cylinder_mass: float = 0.10
    cylinder_friction: float = 0.5
    observer_gain: float = 0.0
    adaptation: bool | None = None
    grip_test: bool = True

    def __post_init__(self) -> None:
        if self.scenario not in names():
            raise ValueError(f"EpisodeConfig.scenario must be one of {names()}, got {self.scenario!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"EpisodeConfig.seed must be an integer >= 0, got {self.seed!r}")
        if not isinstance(self.plant, ArmParams):
            raise ValueError(f"EpisodeConfig.plant must be an ArmParams, got {type(self.plant).__name__}")
        for name in _SCALES:
            object.__setattr__(self, name, _triple(name, getattr(self, name)))
        if isinstance(self.segments, bool) or not isinstance(self.segments, int) or self.segments < 1:
            raise ValueError(f"EpisodeConfig.segments must be an integer >= 1, got {self.segments!r}")
        for name, (optional, strict) in _NUMBERS.items():
            object.__setattr__(self, name, _number(name, getattr(self, name), optional, strict))
        _check_limits(self)
        for name in ("grip_test", "adaptation"):
            v = getattr(self, name)
            if not isinstance(v, bool) and not (name == "adaptation" and v is None):
                either = "true or false" if name == "grip_test" else "true, false or none"
                raise ValueError(f"EpisodeConfig.{name} must be {either}, got {v!r}")
        _check_plant(self)
        _check_scene(self)

    # -- derived -----------------------------------------------------------------------
    def log_bytes(self) -> int:
        """Memory [bytes] the run's log needs: one row of floats per control step
        (the MuJoCo state grows with the segments); the scenario's default duration is
        taken as 60 s where the configuration gives none."""
        steps = (self.duration if self.duration is not None else 60.0) * self.control_hz
        per_row = 2 * (6 * self.segments + 10) + 80
        return int(steps * per_row * 8)

    def model_params(self) -> ArmParams:
        """The controller's model: the plant scaled per section."""
        d = self.model_damping_scale
        return self.plant.scaled(
            mass=self.model_mass_scale,
            bending_stiffness=self.model_bending_scale,
            axial_stiffness=self.model_axial_scale,
            bending_damping=d,
            axial_damping=d,
        )

    def observer(self):
        """The controller's :class:`~octarm_mj.control.observer.ObserverGains`, or None (off)."""
        from octarm_mj.control.observer import ObserverGains

        return ObserverGains(self.observer_gain) if self.observer_gain > 0 else None

    def adaptation_gains(self):
        """The controller's :class:`~octarm_mj.control.adaptation.AdaptationGains`, or None (off)."""
        from octarm_mj.control.adaptation import AdaptationGains

        on = self.adaptation if self.adaptation is not None else bool(info(self.scenario).adaptation)
        return AdaptationGains() if on else None

    def with_overrides(self, **kw: Any) -> EpisodeConfig:
        """A copy with some fields replaced (None values are ignored)."""
        return replace(self, **{k: v for k, v in kw.items() if v is not None})

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["plant"] = {f.name: list(getattr(self.plant, f.name)) for f in fields(self.plant)}
        for k in _SCALES:
            d[k] = list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"EpisodeConfig has no field(s) {sorted(unknown)}")
        d = dict(d)
        if "plant" in d:
            pd = d["plant"]
            if not isinstance(pd, dict):
                raise ValueError(f"EpisodeConfig.plant must be a table of ArmParams fields, got {pd!r}")
            pk = {f.name for f in fields(ArmParams)}
            bad = set(pd) - pk
            if bad:
                raise ValueError(f"ArmParams has no field(s) {sorted(bad)}")
            d["plant"] = ArmParams(**{k: tuple(v) for k, v in pd.items()})
        for k in (
            "duration",
            "switch_at",
            "kp",
            "kv",
            "kn",
            "snr_db",
            "adaptation",
            "joint_limit_timeconst",
            "object_x",
            "object_y",
            "goal_x",
            "goal_y",
        ):
            if d.get(k) == "none":
                d[k] = None
        return cls(**d)


def _toml_value(v: Any) -> str:
    if v is None:
        return '"none"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def save_config(cfg: EpisodeConfig, path: str) -> None:
    """Write ``cfg`` as TOML (``none`` for unset optional values)."""
    d = cfg.to_dict()
    plant = d.pop("plant")
    lines = ["# octarm_mj episode configuration"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in d.items()]
    lines += ["", "[plant]"] + [f"{k} = {_toml_value(v)}" for k, v in plant.items()]
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def load_config(path: str) -> EpisodeConfig:
    """Read and validate a TOML configuration (errors name the field)."""
    try:
        with open(path, "rb") as f:
            d = tomllib.load(f)
    except OSError as exc:
        raise ValueError(f"cannot read config {path!r}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config {path!r} is not valid TOML: {exc}") from None
    try:
        return EpisodeConfig.from_dict(d)
    except TypeError as exc:
        raise ValueError(f"config {path!r}: {exc}") from None


_DEFAULTS = {f.name: f.default for f in fields(EpisodeConfig)}


# name -> (None allowed, strict: True > 0, False >= 0, None any sign)
_NUMBERS: dict[str, tuple[bool, bool | None]] = {
    "duration": (True, True),
    "switch_at": (True, True),
    "kp": (True, True),
    "kv": (True, False),
    "kn": (True, False),
    "snr_db": (True, True),
    "control_hz": (False, True),
    "actuator_delay_s": (False, False),
    "joint_limit_timeconst": (True, True),
    "object_x": (True, None),
    "object_y": (True, None),
    "goal_x": (True, None),
    "goal_y": (True, None),
    "cylinder_dx": (False, None),
    "cylinder_dy": (False, None),
    "cylinder_radius": (False, True),
    "cylinder_mass": (False, True),
    "cylinder_friction": (False, True),
    "observer_gain": (False, False),
}


def _number(name: str, v: Any, optional: bool, strict: bool | None) -> float | None:
    """Field ``name``'s value as a float (None where allowed), or ValueError naming it."""
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f"EpisodeConfig.{name} must be a finite number, got {v!r}")
    if strict is True and v <= 0:
        raise ValueError(f"EpisodeConfig.{name} must be > 0, got {v!r}")
    if strict is False and v < 0:
        raise ValueError(f"EpisodeConfig.{name} must be >= 0, got {v!r}")
    return float(v)


def _check_limits(c: EpisodeConfig) -> None:
    """Timing, rates and sizes within what the loop and the log are built for."""
    for name, hi, unit in (
        ("duration", MAX_DURATION_S, "s"),
        ("switch_at", MAX_DURATION_S, "s"),
        ("actuator_delay_s", MAX_DELAY_S, "s"),
        ("control_hz", MAX_CONTROL_HZ, "Hz"),
    ):
        v = getattr(c, name)
        if v is not None and v > hi:
            raise ValueError(f"EpisodeConfig.{name}={v:g} {unit} is above its limit {hi:g} {unit}")
    jl = c.joint_limit_timeconst
    if jl is not None and not 0.002 <= jl <= 1.0:
        raise ValueError(f"EpisodeConfig.joint_limit_timeconst must be in [0.002, 1] s, got {jl:g}")
    if c.segments > MAX_SEGMENTS:
        raise ValueError(f"EpisodeConfig.segments={c.segments} is above its limit {MAX_SEGMENTS}")
    if 1000.0 % c.control_hz > 1e-9 and c.control_hz < 1000.0:
        raise ValueError(f"EpisodeConfig.control_hz must divide 1000 Hz or exceed it, got {c.control_hz!r}")


def _check_plant(c: EpisodeConfig) -> None:
    """What the scenario's plant takes: no MuJoCo fields on the analytic plant, a MuJoCo
    arm's damping, the log's size, the identification and the observer."""
    sc = info(c.scenario)
    if sc.plant == "analytic":
        for name in _MUJOCO_ONLY:
            if getattr(c, name) != _DEFAULTS[name]:
                raise ValueError(
                    f"EpisodeConfig.{name} does not apply to scenario {c.scenario!r} (analytic plant)"
                )
    if sc.plant == "mujoco":
        from octarm_mj.plant.mujoco.mjcf import check_damping

        try:
            check_damping(c.plant)
        except ValueError as exc:
            raise ValueError(f"EpisodeConfig.plant: {exc}") from None
    need = c.log_bytes()
    if need > MAX_LOG_BYTES:
        raise ValueError(
            f"EpisodeConfig: the run's log would need {need / 2**30:.1f} GiB "
            f"(duration x control_hz x segments); the limit is {MAX_LOG_BYTES / 2**30:.0f} GiB"
        )
    if c.adaptation and sc.adaptation is None:
        raise ValueError(
            f"EpisodeConfig.adaptation is for the MuJoCo scenarios (tip, grasp), not {c.scenario!r}"
        )
    if c.switch_at is not None and not sc.switch:
        raise ValueError(f"EpisodeConfig.switch_at does not apply to scenario {c.scenario!r}")
    if c.observer_gain >= 2.0 * c.control_hz:
        raise ValueError(
            f"EpisodeConfig.observer_gain={c.observer_gain} 1/s is unstable at "
            f"control_hz={c.control_hz} (need observer_gain < 2 x control_hz)"
        )


def _check_scene(c: EpisodeConfig) -> None:
    """The object (its size, its placement as the planner takes it), the goal (for a
    scenario with one) and the perception offset."""
    sc = info(c.scenario)
    if not 0.005 <= c.cylinder_radius <= 0.06:
        raise ValueError(
            f"EpisodeConfig.cylinder_radius={c.cylinder_radius} m is outside [0.005, 0.06] m "
            "(the tip section cannot wrap a larger one within its curvature limit)"
        )
    if (c.object_x is None) != (c.object_y is None):
        raise ValueError("EpisodeConfig.object_x and object_y must be given together")
    if c.object_x is not None and c.object_y is not None:
        if not sc.scene:
            raise ValueError(f"EpisodeConfig.object_x, object_y do not apply to scenario {c.scenario!r}")
        from octarm_mj.planning.planner import GraspObject

        try:
            GraspObject(c.object_x, c.object_y, c.cylinder_radius, c.cylinder_mass, c.cylinder_friction)
        except ValueError as exc:
            raise ValueError(f"EpisodeConfig: {exc}") from None
    if (c.goal_x is None) != (c.goal_y is None):
        raise ValueError("EpisodeConfig.goal_x and goal_y must be given together")
    if c.goal_x is not None and not sc.goal:
        raise ValueError(f"EpisodeConfig.goal_x, goal_y do not apply to scenario {c.scenario!r}")
    if c.goal_x is not None and c.object_x is None:
        raise ValueError("EpisodeConfig.goal_x, goal_y need the object's place (object_x, object_y)")
    if math.hypot(c.cylinder_dx, c.cylinder_dy) > 0.2:
        raise ValueError(
            f"EpisodeConfig.cylinder_dx, cylinder_dy = ({c.cylinder_dx}, {c.cylinder_dy}) m "
            "puts it outside the workspace of the approach (|offset| <= 0.2 m)"
        )


_MUJOCO_ONLY = (
    "segments", "actuator_delay_s", "joint_limit_timeconst", "cylinder_radius", "cylinder_mass",
    "cylinder_friction",
)  # fmt: skip
