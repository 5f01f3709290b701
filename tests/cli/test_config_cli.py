"""Episode configuration (TOML), the command line's bad-input handling, determinism
(serial and through Dask) and a failed episode's reason.

Property-based tests (hypothesis) draw valid and invalid configurations; the settings
are derandomized (seeded) so CI is repeatable.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.cli.run import main as run_main
from octarm_mj.model.params import ArmParams
from octarm_mj.scenarios import run_episode
from octarm_mj.scenarios.config import FLAT_NAMES, EpisodeConfig, load_config, save_config
from octarm_mj.scenarios.specs import (
    ControllerSpec,
    ModelErrors,
    NoiseSpec,
    ObjectSpec,
    PlantSpec,
    TimingSpec,
)

SETTINGS = settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)

pos = st.floats(0.01, 100.0, allow_nan=False)
scale = st.floats(0.5, 1.5, allow_nan=False)


@st.composite
def configs(draw):
    scenario = draw(st.sampled_from(["paper", "tip", "grasp"]))
    adapt = [None, False] if scenario == "paper" else [None, False, True]
    return EpisodeConfig(
        scenario=scenario,
        seed=draw(st.integers(0, 10_000)),
        timing=TimingSpec(
            duration=draw(st.one_of(st.none(), st.floats(0.1, 100.0))),
            switch_at=None if scenario == "tip" else draw(st.one_of(st.none(), st.floats(0.1, 30.0))),
            control_hz=draw(st.sampled_from([1000.0, 500.0, 250.0, 2000.0])),
            actuator_delay_s=0.0 if scenario == "paper" else draw(st.floats(0.0, 0.05)),
        ),
        plant=PlantSpec(
            arm=ArmParams().scaled(mass=draw(scale), bending_stiffness=draw(scale)),
            segments=10 if scenario == "paper" else draw(st.integers(1, 60)),
            joint_limit_timeconst=None
            if scenario == "paper"
            else draw(st.one_of(st.none(), st.floats(0.002, 1.0))),
        ),
        model=ModelErrors(mass=tuple(draw(st.lists(scale, min_size=3, max_size=3))), bending=draw(scale)),
        controller=ControllerSpec(
            adaptation=draw(st.sampled_from(adapt)),
            kp=draw(st.one_of(st.none(), pos)),
            kv=draw(st.one_of(st.none(), st.floats(0.0, 50.0))),
            kn=draw(st.one_of(st.none(), st.floats(0.0, 50.0))),
            observer_gain=draw(st.sampled_from([0.0, 10.0, 300.0])),
        ),
        noise=NoiseSpec(snr_db=draw(st.one_of(st.none(), st.floats(1.0, 120.0)))),
        object=ObjectSpec(
            dx=draw(st.floats(-0.1, 0.1)),
            radius=0.035 if scenario == "paper" else draw(st.floats(0.01, 0.06)),
        ),
    )


@pytest.mark.episode
@SETTINGS
@given(cfg=configs())
def test_toml_round_trip(cfg, tmp_path):
    # Exact equality: floats are written with repr() and read back bit-identical.
    path = tmp_path / "c.toml"
    save_config(cfg, str(path))
    assert load_config(str(path)) == cfg


BAD = [
    ("scenario", "swim"),
    ("duration", 1e9),
    ("actuator_delay_s", 1e5),
    ("control_hz", 1e7),
    ("segments", 200),
    ("seed", -1),
    ("seed", 1.5),
    ("duration", 0.0),
    ("duration", math.nan),
    ("switch_at", 0.0),
    ("switch_at", math.inf),
    ("kp", -1.0),
    ("kv", -0.1),
    ("segments", 0),
    ("segments", 2.5),
    ("snr_db", 0.0),
    ("snr_db", -3.0),
    ("control_hz", 0.0),
    ("control_hz", 300.0),
    ("actuator_delay_s", -0.01),
    ("cylinder_radius", -0.01),
    ("cylinder_radius", 0.5),
    ("cylinder_mass", 0.0),
    ("cylinder_friction", math.inf),
    ("model_mass_scale", (1.0, -1.0, 1.0)),
    ("model_axial_scale", (1.0, 1.0)),
    ("cylinder_dx", 0.5),
    ("observer_gain", -1.0),
    ("observer_gain", 2000.0),
    ("adaptation", "yes"),
    ("adaptation", 1),
    ("joint_limit_timeconst", 0.001),
    ("joint_limit_timeconst", 2.0),
    ("joint_limit_timeconst", 0.0),
]


def test_fields_of_another_plant_are_refused_and_memory_is_bounded():
    for field, value in (
        ("segments", 5),
        ("actuator_delay_s", 0.01),
        ("cylinder_radius", 0.04),
        ("joint_limit_timeconst", 0.002),
    ):
        with pytest.raises(ValueError, match=re.escape(f"{FLAT_NAMES[field]} does not apply")):
            EpisodeConfig(scenario="paper").updated(**{field: value})
    with pytest.raises(ValueError, match="GiB"):
        EpisodeConfig(timing=TimingSpec(duration=3000.0), plant=PlantSpec(segments=60))
    assert EpisodeConfig().log_bytes() < 2**30


def test_switch_at_applies_only_where_the_scenario_switches():
    assert EpisodeConfig(scenario="grasp", timing=TimingSpec(switch_at=1.0)).timing.switch_at == 1.0
    assert EpisodeConfig(scenario="paper", timing=TimingSpec(switch_at=12.0)).timing.switch_at == 12.0
    with pytest.raises(ValueError, match="switch_at"):
        EpisodeConfig(scenario="tip", timing=TimingSpec(switch_at=1.0))


def test_adaptation_default_and_paper_refusal():
    assert EpisodeConfig(scenario="grasp").adaptation_gains() is not None  # on by default
    assert EpisodeConfig(scenario="tip").adaptation_gains() is None  # the paper's law
    assert (
        EpisodeConfig(scenario="tip", controller=ControllerSpec(adaptation=True)).adaptation_gains()
        is not None
    )
    assert (
        EpisodeConfig(scenario="grasp", controller=ControllerSpec(adaptation=False)).adaptation_gains()
        is None
    )
    with pytest.raises(ValueError, match="adaptation"):
        EpisodeConfig(scenario="paper", controller=ControllerSpec(adaptation=True))


@pytest.mark.parametrize(("field", "value"), BAD)
def test_bad_fields_name_themselves(field, value):
    """A bad value is refused with the field's place in the configuration, whether it is
    given by its path or by the command line's flat name."""
    path = FLAT_NAMES.get(field, field)
    with pytest.raises(ValueError, match=re.escape(path)):
        EpisodeConfig().updated(**{field: value})
    with pytest.raises(ValueError, match=re.escape(path)):
        EpisodeConfig().updated(**{path: value})


@SETTINGS
@given(value=st.one_of(st.floats(max_value=0.0), st.just(math.nan), st.just(-math.inf)))
def test_bad_snr_property(value):
    with pytest.raises(ValueError, match="snr_db"):
        EpisodeConfig(noise=NoiseSpec(snr_db=value))


def test_load_config_errors(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text("segmnets = 3\n")
    with pytest.raises(ValueError, match="segmnets"):
        load_config(str(p))
    p.write_text("segments = [\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(str(p))
    p.write_text("[plant]\nmass = [1.0, -1.0, 1.0]\n")
    with pytest.raises(ValueError, match="mass"):
        load_config(str(p))
    with pytest.raises(ValueError, match="cannot read"):
        load_config(str(tmp_path / "missing.toml"))


def test_model_params_scales_per_section():
    cfg = EpisodeConfig(model=ModelErrors(mass=(1.2, 1.0, 0.8), bending=0.9))
    m = cfg.model_params()
    assert m.mass == pytest.approx((0.9 * 1.2, 0.6, 0.35 * 0.8))
    assert m.bending_stiffness == pytest.approx(tuple(0.9 * x for x in ArmParams().bending_stiffness))
    assert m.rest_length == ArmParams().rest_length  # geometry is not mismatched


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--scenario", "swim"], "swim"),
        (["--snr", "0"], "--snr"),
        (["--snr", "-5"], "--snr"),
        (["--segments", "0"], "--segments"),
        (["--cylinder-radius", "-0.01"], "--cylinder-radius"),
        (["--cylinder-radius", "0.3"], "cylinder_radius"),
        (["--duration", "abc"], "--duration"),
        (["--bogus"], "--bogus"),
        (["--observer", "-3"], "--observer"),
        (["--observer", "5000"], "observer_gain"),
        (["--adapt", "--no-adapt"], "--no-adapt"),
        (["--scenario", "paper", "--adapt"], "adaptation"),
        (["--config", "/nonexistent/c.toml"], "c.toml"),
    ],
)
def test_cli_rejects_bad_input_with_one_line(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        run_main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err


def _strip(m):
    """Metrics without the timing fields, as canonical JSON (NaN == NaN there)."""
    import json

    return json.dumps(
        {k: v for k, v in m.items() if "wall" not in k and "realtime" not in k}, sort_keys=True, default=str
    )


TIP_SHORT = EpisodeConfig(
    scenario="tip", seed=3, timing=TimingSpec(duration=0.3), noise=NoiseSpec(snr_db=50.0)
)


@pytest.mark.episode
def test_same_config_same_metrics_serial():
    a, b = run_episode(TIP_SHORT), run_episode(TIP_SHORT)
    assert _strip(a) == _strip(b)
    c = run_episode(replace(TIP_SHORT, seed=4))
    assert _strip(c) != _strip(a)


@pytest.mark.episode
def test_same_config_same_metrics_through_dask():
    distributed = pytest.importorskip("distributed")
    serial = run_episode(TIP_SHORT)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = client.submit(run_episode, TIP_SHORT.to_dict(), pure=False).result()
    assert _strip(remote) == _strip(serial)


@pytest.mark.episode
def test_failed_grasp_ends_with_a_reason_not_a_crash(tmp_path):
    # The cylinder moved 18 cm away (up-left) from where the approach aims: never touched.
    cfg = EpisodeConfig(
        scenario="grasp", timing=TimingSpec(duration=4.5), object=ObjectSpec(dx=-0.1, dy=0.15)
    )
    m = run_episode(cfg, out=str(tmp_path))
    assert m["success"] is False and m["reason"] == "no contact"
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "log.npz").exists()
    assert (tmp_path / "config.toml").exists()
    assert load_config(str(tmp_path / "config.toml")) == cfg


def test_actuator_delay_shifts_controls():
    # With a 5 ms delay the motors see the controls of 5 steps earlier (zeros before).
    import mujoco

    from octarm_mj import Gains, HoldPose, TaskSpaceController, build_mjcf, pose, qpos_from_q
    from octarm_mj.plant.mujoco.loop import run_mujoco

    p = ArmParams()
    q = np.array([0.3, 0.28, 0.26, 1.0, 0.5, -0.3])
    logs = []
    for delay in (0, 5):
        m = mujoco.MjModel.from_xml_string(build_mjcf(p, 3, "arm"))
        d = mujoco.MjData(m)
        d.qpos[:] = qpos_from_q(m, q)
        mujoco.mj_forward(m, d)
        ctrl = TaskSpaceController(p, Gains(), HoldPose(tuple(pose(q, 3.0) + [0.01, 0, 0])))
        logs.append(run_mujoco(m, d, ctrl, duration=0.02, delay_steps=delay))
    assert np.all(logs[1].ctrl[:5] == 0)
    assert np.allclose(logs[1].ctrl[5], logs[0].ctrl[0])


def test_ctrl_c_keeps_the_log_analytic_and_mujoco():
    # A KeyboardInterrupt raised inside the loop (as Ctrl-C would) ends the run with
    # status "interrupted" and the finite rows logged so far, in both plants.
    import mujoco

    from octarm_mj import Gains, HoldPose, TaskSpaceController, build_mjcf, pose, qpos_from_q, simulate
    from octarm_mj.plant.mujoco.loop import run_mujoco

    p = ArmParams()
    q = np.array([0.3, 0.28, 0.26, 1.0, 0.5, -0.3])

    def interrupt(t, *args):
        if t >= 0.05:
            raise KeyboardInterrupt

    ctrl = TaskSpaceController(p, Gains(), HoldPose(tuple(pose(q, 3.0))))
    log = simulate(p, ctrl, q, duration=1.0, on_step=interrupt)
    assert log.status == "interrupted" and 40 <= len(log.t) <= 51 and np.all(np.isfinite(log.q))
    m = mujoco.MjModel.from_xml_string(build_mjcf(p, 3, "arm"))
    d = mujoco.MjData(m)
    d.qpos[:] = qpos_from_q(m, q)
    mujoco.mj_forward(m, d)
    ctrl = TaskSpaceController(p, Gains(), HoldPose(tuple(pose(q, 3.0))))
    mlog = run_mujoco(m, d, ctrl, duration=1.0, on_step=interrupt)
    assert mlog.status == "interrupted" and 40 <= len(mlog.t) <= 51 and np.all(np.isfinite(mlog.qpos))


@pytest.mark.episode
def test_checkpoints_keep_the_log_of_a_killed_run(tmp_path):
    # The log is written every simulated second while running: a run killed after 1.5 s
    # (here: stopped by an exception from inside the loop that is *not* handled, as a
    # crash would be) leaves its first second as checkpoint chunks (each second's new
    # rows only) and a "running" metrics.json.
    import json

    from octarm_mj.scenarios.grasp.events import GraspEvents

    orig = GraspEvents.__call__

    def boom(self, t, *a):
        if t >= 1.5:
            raise RuntimeError("simulated crash")
        return orig(self, t, *a)

    orig_compiled = GraspEvents.compiled_events
    GraspEvents.__call__ = boom
    GraspEvents.compiled_events = lambda self, data: None  # type: ignore[method-assign]  # every step in Python
    try:
        with pytest.raises(RuntimeError, match="simulated crash"):
            run_episode(EpisodeConfig(scenario="grasp", timing=TimingSpec(duration=3.0)), out=str(tmp_path))
    finally:
        GraspEvents.__call__ = orig
        GraspEvents.compiled_events = orig_compiled  # type: ignore[method-assign]
    from octarm_mj.scenarios.base import load_partial_log

    assert not (tmp_path / "log.npz").exists() and len(list(tmp_path.glob("log.part*.npz"))) == 1
    d = load_partial_log(str(tmp_path))
    assert 0.99 <= float(d["time"][-1]) <= 1.5 and len(d["time"]) == len(d["qpos"])
    assert np.all(np.diff(d["time"]) > 0)
    assert json.loads((tmp_path / "metrics.json").read_text())["status"] == "running"


def test_switch_at_gives_the_papers_timed_switch():
    # --switch-at: the grasping mode starts at the given time (before any contact here),
    # at the planned material coordinate, and the task point holds its pose from then on.
    from octarm_mj.scenarios.grasp.scenario import run_grasp

    log, ev, _, _ = run_grasp(
        EpisodeConfig(timing=TimingSpec(switch_at=1.0, duration=1.5), noise=NoiseSpec(snr_db=None))
    )
    assert ev.contact_time == pytest.approx(1.0, abs=1e-3)
    assert ev.contact_u == pytest.approx(2.1)
    k = np.searchsorted(log.t, 1.0 - 1e-9)  # first row at t >= 1.0
    assert np.all(log.phase[:k] == 0) and np.all(log.phase[k:] == 1)
    assert np.all(log.u[k:] == pytest.approx(2.1))
    assert np.ptp(log.x_d[k:], axis=0).max() == 0.0  # a hold: x_d constant after the switch


class JointPD:
    """A user's own controller: joint-space PD plus the model's elastic forces."""

    def __init__(self, params, q_ref):
        from octarm_mj import bending_force, extension_force

        self.q_ref = np.asarray(q_ref)
        self.ff = bending_force(params, q_ref) + extension_force(params, q_ref)

    def torque(self, t, q, qd):
        kp = np.array([300.0, 300.0, 300.0, 0.05, 0.05, 0.02])
        return self.ff + kp * (self.q_ref - q) - 0.2 * kp * qd


def test_a_custom_controller_drives_both_plants():
    # Any object with torque(t, q, qd) drives either plant; without a `state` the task
    # fields of the log stay NaN. A joint PD holding a bent pose keeps it on both.
    import mujoco

    from octarm_mj import build_mjcf, qpos_from_q, simulate
    from octarm_mj.plant.mujoco.loop import run_mujoco

    p = ArmParams()
    q = np.array([0.3, 0.28, 0.26, 1.0, 0.5, -0.3])
    log = simulate(p, JointPD(p, q), q, duration=0.5)
    assert log.status == "ok" and np.abs(log.q[-1] - q).max() < 1e-6
    assert np.all(np.isnan(log.e))
    m = mujoco.MjModel.from_xml_string(build_mjcf(p, 5, "arm"))
    d = mujoco.MjData(m)
    d.qpos[:] = qpos_from_q(m, q)
    mujoco.mj_forward(m, d)
    mlog = run_mujoco(m, d, JointPD(p, q), duration=0.5)
    assert mlog.status == "ok" and np.abs(mlog.q_hat[-1] - q).max() < 0.02


@pytest.mark.episode
@pytest.mark.parametrize(
    "cfg",
    [
        EpisodeConfig(scenario="paper", timing=TimingSpec(duration=1.0, switch_at=0.5)),
        EpisodeConfig(scenario="tip", seed=2, timing=TimingSpec(duration=0.3)),
        EpisodeConfig(
            scenario="grasp", timing=TimingSpec(duration=1.2, switch_at=0.6), object=ObjectSpec(mass=0.2)
        ),
        EpisodeConfig(
            scenario="grasp", timing=TimingSpec(duration=1.0), object=ObjectSpec(x=0.5, y=0.1, radius=0.04)
        ),
    ],
    ids=["paper", "tip", "grasp-timed-switch", "grasp-planned"],
)
def test_replaying_a_written_config_reproduces_the_run(cfg, tmp_path):
    # Every option that changes a run is in its config.toml: the replay's metrics equal
    # the original's (timings aside).
    a = run_episode(cfg, out=str(tmp_path / "a"))
    replay = load_config(str(tmp_path / "a" / "config.toml"))
    assert replay == cfg
    b = run_episode(replay, out=str(tmp_path / "b"))
    assert _strip({k: v for k, v in a.items() if k != "plan"}) == _strip(
        {k: v for k, v in b.items() if k != "plan"}
    )
