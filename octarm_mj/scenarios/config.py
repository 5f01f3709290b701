"""One episode's configuration: a frozen dataclass of validated parts, saved and loaded as TOML.

An :class:`EpisodeConfig` is a scenario and a seed, whether the grasp's grip test runs,
and its parts (:mod:`octarm_mj.scenarios.specs`): ``timing``, ``plant``, ``model`` (the
controller's model errors), ``controller``, ``noise``, ``object`` and ``goal``. Each part
validates itself; the configuration checks what depends on the scenario (a field that
does not apply to it, the MuJoCo arm's damping, the log's size, the observer against the
control rate), and a scenario's own ``check`` what its planner decides (a placement it
cannot grasp). ``python -m octarm_mj.run --config FILE`` runs one; command-line options
override its fields; every run writes the configuration it used as ``config.toml``.

A field is named by its part and name, ``"timing.duration"``; the command line's names
(:data:`FLAT_NAMES`: ``duration``, ``cylinder_radius``, ...) name the same fields, and a
TOML file written with them at its top level (the flat layout) loads as well.

    >>> cfg = EpisodeConfig(scenario="grasp", timing=TimingSpec(duration=5.0))
    >>> cfg.updated(cylinder_radius=0.04).object.radius
    0.04
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, fields, replace
from typing import Any

from octarm_mj.model.params import ArmParams
from octarm_mj.scenarios import info, names
from octarm_mj.scenarios.specs import (
    ControllerSpec,
    GoalSpec,
    ModelErrors,
    NoiseSpec,
    ObjectSpec,
    PlantSpec,
    TimingSpec,
)
from octarm_mj.util.outputs import atomic_path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

__all__ = ["FLAT_NAMES", "PARTS", "EpisodeConfig", "load_config", "save_config"]

MAX_LOG_BYTES = 4 * 2**30

# the configuration's parts: name -> spec class
PARTS: dict[str, type] = {
    "timing": TimingSpec,
    "plant": PlantSpec,
    "model": ModelErrors,
    "controller": ControllerSpec,
    "noise": NoiseSpec,
    "object": ObjectSpec,
    "goal": GoalSpec,
}

# the command line's (and the flat TOML layout's) names of the parts' fields
FLAT_NAMES: dict[str, str] = {
    "duration": "timing.duration",
    "switch_at": "timing.switch_at",
    "control_hz": "timing.control_hz",
    "actuator_delay_s": "timing.actuator_delay_s",
    "segments": "plant.segments",
    "joint_limit_timeconst": "plant.joint_limit_timeconst",
    "model_mass_scale": "model.mass",
    "model_bending_scale": "model.bending",
    "model_axial_scale": "model.axial",
    "model_damping_scale": "model.damping",
    "kp": "controller.kp",
    "kv": "controller.kv",
    "kn": "controller.kn",
    "observer_gain": "controller.observer_gain",
    "adaptation": "controller.adaptation",
    "snr_db": "noise.snr_db",
    "object_x": "object.x",
    "object_y": "object.y",
    "cylinder_radius": "object.radius",
    "cylinder_mass": "object.mass",
    "cylinder_friction": "object.friction",
    "cylinder_dx": "object.dx",
    "cylinder_dy": "object.dy",
    "goal_x": "goal.x",
    "goal_y": "goal.y",
}

# fields that only a MuJoCo scenario has (the analytic plant has no segments, delay or object)
_MUJOCO_ONLY = (
    "plant.segments", "plant.joint_limit_timeconst", "timing.actuator_delay_s", "object.radius",
    "object.mass", "object.friction",
)  # fmt: skip


@dataclass(frozen=True)
class EpisodeConfig:
    """One episode.

    Attributes:
        scenario: a registered scenario (:func:`octarm_mj.scenarios.names`).
        seed: noise seed (an integer >= 0).
        timing: a :class:`~octarm_mj.scenarios.specs.TimingSpec` (duration, switch,
            control rate, actuator delay).
        plant: a :class:`~octarm_mj.scenarios.specs.PlantSpec` (the true arm, its MuJoCo
            segments, its joint limits' stiffness).
        model: a :class:`~octarm_mj.scenarios.specs.ModelErrors` (the controller's model
            as per-section factors on the plant's parameters).
        controller: a :class:`~octarm_mj.scenarios.specs.ControllerSpec` (gains, observer,
            stiffness identification).
        noise: a :class:`~octarm_mj.scenarios.specs.NoiseSpec`.
        object: an :class:`~octarm_mj.scenarios.specs.ObjectSpec` (the cylinder and its
            placement).
        goal: a :class:`~octarm_mj.scenarios.specs.GoalSpec` (where the carry puts it).
        grip_test: (grasp) after the hold test, ramp a push in each of 8 directions until
            the cylinder slips 1 cm (:mod:`octarm_mj.scenarios.grasp.hold`).
    """

    scenario: str = "grasp"
    seed: int = 0
    timing: TimingSpec = field(default_factory=TimingSpec)
    plant: PlantSpec = field(default_factory=PlantSpec)
    model: ModelErrors = field(default_factory=ModelErrors)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    object: ObjectSpec = field(default_factory=ObjectSpec)
    goal: GoalSpec = field(default_factory=GoalSpec)
    grip_test: bool = True

    def __post_init__(self) -> None:
        if self.scenario not in names():
            raise ValueError(f"EpisodeConfig.scenario must be one of {names()}, got {self.scenario!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"EpisodeConfig.seed must be an integer >= 0, got {self.seed!r}")
        for name, cls in PARTS.items():
            if not isinstance(getattr(self, name), cls):
                got = type(getattr(self, name)).__name__
                raise ValueError(f"EpisodeConfig.{name} must be a {cls.__name__}, got {got}")
        if not isinstance(self.grip_test, bool):
            raise ValueError(f"EpisodeConfig.grip_test must be true or false, got {self.grip_test!r}")
        _check_scenario(self)

    # -- derived -----------------------------------------------------------------------
    def get(self, path: str) -> Any:
        """The value of a field by its path (``"timing.duration"``) or flat name."""
        path = FLAT_NAMES.get(path, path)
        part, _, name = path.partition(".")
        return getattr(getattr(self, part), name) if name else getattr(self, part)

    def log_bytes(self) -> int:
        """Memory [bytes] the run's log needs: one row of floats per control step
        (the MuJoCo state grows with the segments); the scenario's default duration is
        taken as 60 s where the configuration gives none."""
        t = self.timing
        steps = (t.duration if t.duration is not None else 60.0) * t.control_hz
        per_row = 2 * (6 * self.plant.segments + 10) + 80
        return int(steps * per_row * 8)

    def model_params(self) -> ArmParams:
        """The controller's model: the plant scaled per section."""
        return self.model.apply(self.plant.arm)

    def observer(self) -> Any:
        """The controller's :class:`~octarm_mj.control.observer.ObserverGains`, or None (off)."""
        return self.controller.observer()

    def adaptation_gains(self) -> Any:
        """The controller's :class:`~octarm_mj.control.adaptation.AdaptationGains`, or None (off)."""
        from octarm_mj.control.adaptation import AdaptationGains

        a = self.controller.adaptation
        on = a if a is not None else bool(info(self.scenario).adaptation)
        return AdaptationGains() if on else None

    # -- changed copies ----------------------------------------------------------------
    def updated(self, **kw: Any) -> EpisodeConfig:
        """A copy with fields replaced, each named by its path (``**{"timing.duration":
        5.0}``), its flat name (``duration=5.0``) or as a top-level field (``scenario``,
        ``seed``, ``grip_test``, or a whole part)."""
        top: dict[str, Any] = {}
        parts: dict[str, dict[str, Any]] = {}
        for key, v in kw.items():
            path = FLAT_NAMES.get(key, key)
            part, _, name = path.partition(".")
            if not name:
                if part not in _TOP:
                    raise ValueError(f"EpisodeConfig has no field {key!r}")
                top[part] = v
            elif part not in PARTS or name not in _PART_FIELDS[part]:
                raise ValueError(f"EpisodeConfig has no field {key!r}")
            else:
                parts.setdefault(part, {})[name] = v
        try:
            for part, sub in parts.items():
                top[part] = replace(top.get(part, getattr(self, part)), **sub)
            return replace(self, **top)
        except ValueError as exc:
            raise ValueError(_given_as(str(exc), kw)) from None

    def with_overrides(self, **kw: Any) -> EpisodeConfig:
        """:meth:`updated` with the None values left out (unset options)."""
        return self.updated(**{k: v for k, v in kw.items() if v is not None})

    # -- as data -------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """Plain data (lists for tuples, nested by part): :meth:`from_dict`'s input."""
        d: dict[str, Any] = {"scenario": self.scenario, "seed": self.seed, "grip_test": self.grip_test}
        for name in PARTS:
            spec = getattr(self, name)
            d[name] = {f.name: _plain(getattr(spec, f.name)) for f in fields(spec)}
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EpisodeConfig:
        """The configuration of ``d``: nested by part (:meth:`to_dict`), or with the flat
        names at the top level; the string ``"none"`` stands for None."""
        if not isinstance(d, dict):
            raise ValueError(f"EpisodeConfig needs a table of fields, got {d!r}")
        kw: dict[str, Any] = {}
        for key, v in d.items():
            if key in PARTS:
                kw.update(_part_items(key, v))
            elif key in _TOP or key in FLAT_NAMES:
                kw[key] = _none(v)
            else:
                raise ValueError(f"EpisodeConfig has no field {key!r}")
        return cls().updated(**kw)


_TOP = ("scenario", "seed", "grip_test", *PARTS)
_PART_FIELDS = {name: {f.name for f in fields(cls)} for name, cls in PARTS.items()}
_DEFAULTS = {
    f"{name}.{f.name}": getattr(spec, f.name)
    for name, spec in ((n, c()) for n, c in PARTS.items())
    for f in fields(spec)
}


def _given_as(msg: str, kw: dict[str, Any]) -> str:
    """``msg`` with the flat names it was given by, for the fields it names."""
    flat = [k for k in kw if k in FLAT_NAMES and FLAT_NAMES[k] in msg]
    return msg + (f" (given as {', '.join(flat)})" if flat else "")


def _plain(v: Any) -> Any:
    if isinstance(v, ArmParams):
        return {f.name: list(getattr(v, f.name)) for f in fields(v)}
    return list(v) if isinstance(v, tuple) else v


def _none(v: Any) -> Any:
    return None if isinstance(v, str) and v == "none" else v


def _part_items(part: str, table: Any) -> dict[str, Any]:
    """The dotted items of one part's table; a ``plant`` table may hold the arm's fields
    at its own level (the flat layout's ``[plant]``)."""
    if not isinstance(table, dict):
        raise ValueError(f"EpisodeConfig.{part} must be a table of fields, got {table!r}")
    arm_fields = {f.name for f in fields(ArmParams)}
    out: dict[str, Any] = {}
    arm: dict[str, Any] = {}
    for k, v in table.items():
        if part == "plant" and k == "arm":
            if not isinstance(v, dict):
                raise ValueError(f"EpisodeConfig.plant.arm must be a table of ArmParams fields, got {v!r}")
            arm.update(v)
        elif part == "plant" and k in arm_fields:
            arm[k] = v
        elif k in _PART_FIELDS[part]:
            out[f"{part}.{k}"] = _none(v)
        else:
            raise ValueError(f"EpisodeConfig.{part} has no field {k!r}")
    if arm:
        bad = set(arm) - arm_fields
        if bad:
            raise ValueError(f"ArmParams has no field(s) {sorted(bad)}")
        try:
            out["plant.arm"] = ArmParams(**{k: tuple(v) for k, v in arm.items()})
        except TypeError:
            raise ValueError(
                f"EpisodeConfig.plant.arm: each field must be a list of numbers, got {arm!r}"
            ) from None
    return out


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
    """Write ``cfg`` as TOML, a table per part (``none`` for unset optional values)."""
    d = cfg.to_dict()
    lines = ["# octarm_mj episode configuration"]
    lines += [f"{k} = {_toml_value(d[k])}" for k in ("scenario", "seed", "grip_test")]
    for part in PARTS:
        table = dict(d[part])
        arm = table.pop("arm", None)
        lines += ["", f"[{part}]"] + [f"{k} = {_toml_value(v)}" for k, v in table.items()]
        if arm is not None:
            lines += ["", f"[{part}.arm]"] + [f"{k} = {_toml_value(v)}" for k, v in arm.items()]
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")


def load_config(path: str) -> EpisodeConfig:
    """Read and validate a TOML configuration (errors name the file and the field)."""
    try:
        with open(path, "rb") as f:
            d = tomllib.load(f)
    except OSError as exc:
        raise ValueError(f"cannot read config {path!r}: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"config {path!r} is not valid TOML: {exc}") from None
    try:
        return EpisodeConfig.from_dict(d)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"config {path!r}: {exc}") from None


def _check_scenario(c: EpisodeConfig) -> None:
    """What depends on the scenario: fields it does not have, its plant's needs, the log's
    size, the observer against the control rate, the object and goal it takes."""
    sc = info(c.scenario)
    if sc.plant == "analytic":
        for path in _MUJOCO_ONLY:
            if c.get(path) != _DEFAULTS[path]:
                raise ValueError(
                    f"EpisodeConfig.{path} does not apply to scenario {c.scenario!r} (analytic plant)"
                )
    if sc.plant == "mujoco":
        from octarm_mj.plant.mujoco.mjcf import check_damping

        try:
            check_damping(c.plant.arm)
        except ValueError as exc:
            raise ValueError(f"EpisodeConfig.plant.arm: {exc}") from None
    need = c.log_bytes()
    if need > MAX_LOG_BYTES:
        raise ValueError(
            f"EpisodeConfig: the run's log would need {need / 2**30:.1f} GiB "
            f"(duration x control_hz x segments); the limit is {MAX_LOG_BYTES / 2**30:.0f} GiB"
        )
    if c.controller.adaptation and sc.adaptation is None:
        raise ValueError(
            "EpisodeConfig.controller.adaptation is for the MuJoCo scenarios (tip, grasp), "
            f"not {c.scenario!r}"
        )
    if c.timing.switch_at is not None and not sc.switch:
        raise ValueError(f"EpisodeConfig.timing.switch_at does not apply to scenario {c.scenario!r}")
    k_o, hz = c.controller.observer_gain, c.timing.control_hz
    if k_o >= 2.0 * hz:
        raise ValueError(
            f"EpisodeConfig.controller.observer_gain={k_o} 1/s is unstable at "
            f"timing.control_hz={hz} (need observer_gain < 2 x control_hz)"
        )
    if c.object.placed and not sc.scene:
        raise ValueError(f"EpisodeConfig.object.x, object.y do not apply to scenario {c.scenario!r}")
    if c.goal.given and not sc.goal:
        raise ValueError(f"EpisodeConfig.goal.x, goal.y do not apply to scenario {c.scenario!r}")
    if c.goal.given and not c.object.placed:
        raise ValueError("EpisodeConfig.goal.x, goal.y need the object's place (object.x, object.y)")
