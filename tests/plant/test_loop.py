"""The MuJoCo loop's compiled stretches (octarm_mj.plant.mujoco.stretches) against the Python loop.

The reference is the same run with the stretches switched off: every step then goes
through the Python loop (the estimator, the controller's torque(), the actuator map and
mj_step called one by one). MuJoCo is deterministic and both paths do the same
arithmetic in the same order, so the logs must agree bit for bit, not to a tolerance.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import pytest

from octarm_mj.control.trajectory import ConfigPath
from octarm_mj.plant.mujoco import loop as mjsim
from octarm_mj.plant.mujoco import mjraw
from octarm_mj.plant.mujoco import stretches as loop
from octarm_mj.plant.mujoco.hardware import qpos_from_q
from octarm_mj.plant.mujoco.mjcf import build_mjcf
from octarm_mj.scenarios.base import follow_path, path_controller
from octarm_mj.scenarios.calibration import calibrate_stiffness
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.grasp.design import GRASP_GAINS
from octarm_mj.scenarios.specs import ModelErrors, NoiseSpec, ObjectSpec, TimingSpec

pytestmark = pytest.mark.skipif(mjraw.mj_step_function() is None, reason="no libmujoco found (not Linux)")

Q_START = np.array([0.29, 0.28, 0.26, 1.5, -6.0, 0.0])
Q_VIA = np.array([0.30, 0.27, 0.25, 2.0, -4.0, 3.0])
LOG_FIELDS = (
    "t", "qpos", "qvel", "ctrl", "q_hat", "qd_hat", "q_meas", "tau",
    "x", "x_d", "e", "x_mj", "u", "e_N", "singular", "phase",
)  # fmt: skip


class _Switch:
    """A quiet hook: the controller takes a second path at t_switch."""

    def __init__(self, leg: Any, t_switch: float) -> None:
        self.leg, self.t_switch, self.calls = leg, t_switch, 0

    def __call__(self, t: float, model: Any, data: Any, c: Any) -> int:
        self.calls += 1
        if c.trajectory is not self.leg and t >= self.t_switch:
            follow_path(c, self.leg, posture_gain=30.0)
        return 1 if t >= self.t_switch else 0

    def quiet_until(self, t: float) -> float:
        return self.t_switch if t < self.t_switch else math.inf


def _run(
    monkeypatch: pytest.MonkeyPatch, compiled: bool, *, motor_scale: float = 1.0, **kw: Any
) -> tuple[mjsim.MjLog, Any, Any]:
    if not compiled:
        monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
    cfg = EpisodeConfig(scenario="grasp", seed=5, noise=NoiseSpec(snr_db=60.0))
    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg.plant.arm, cfg.plant.segments, "arm"))
    model.actuator_ctrlrange[:] *= motor_scale
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_from_q(model, cfg.plant.arm.q_rest, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    path = ConfigPath(tuple(cfg.plant.arm.q_rest), tuple(Q_VIA), 0.0, 0.3)
    ctrl = path_controller(cfg, GRASP_GAINS, path, mass_prior=0.85, posture_gain=30.0)
    hook = _Switch(ConfigPath(tuple(Q_VIA), tuple(Q_START), 0.35, 0.3), 0.35 - 1e-9)
    log = mjsim.run_mujoco(model, data, ctrl, duration=0.8, snr_db=60.0, seed=5, on_step=hook, **kw)
    monkeypatch.undo()
    return log, ctrl, hook


def test_a_compiled_stretch_logs_what_the_python_loop_logs(monkeypatch):
    """Noise, identification, observer and a path switch by a quiet hook: the same log,
    controller record and identified stiffness bit for bit, with most rows compiled and
    the hook called only where it has something to do."""
    cp: list[Any] = []
    py: list[Any] = []
    log_c, ctrl_c, hook_c = _run(
        monkeypatch, True, on_checkpoint=lambda lg: cp.append(len(lg.t)), checkpoint_dt=0.1
    )
    log_p, ctrl_p, hook_p = _run(
        monkeypatch, False, on_checkpoint=lambda lg: py.append(len(lg.t)), checkpoint_dt=0.1
    )
    assert log_c.status == log_p.status == "ok"
    for name in LOG_FIELDS:
        np.testing.assert_array_equal(getattr(log_c, name), getattr(log_p, name), err_msg=name)
    assert log_c.extra["compiled_rows"] >= 790  # all but the rows the hook is called at
    assert "compiled_rows" not in log_p.extra
    assert hook_p.calls == 801 and hook_c.calls <= 3
    assert cp == py == [100 * i for i in range(1, 9)]
    assert ctrl_c.n_calls == ctrl_p.n_calls == 801
    assert ctrl_c.n_singular == ctrl_p.n_singular
    np.testing.assert_array_equal(ctrl_c.adaptation.rho, ctrl_p.adaptation.rho)
    np.testing.assert_array_equal(ctrl_c.state.x, ctrl_p.state.x)
    assert ctrl_c.state.t == ctrl_p.state.t


def test_a_diverging_run_ends_the_same_way(monkeypatch):
    """A controller far too stiff for the 1 ms period, on motors 10^4 times too strong:
    the run diverges at the same row, with the same status and message, compiled or not."""
    from dataclasses import replace

    def stiff(compiled: bool) -> mjsim.MjLog:
        orig = path_controller

        def make(cfg, gains, *a, **k):  # type: ignore[no-untyped-def]
            return orig(cfg, replace(gains, kp=(4.0e6,) * 3, kv=(4.0e3,) * 3), *a, **k)

        monkeypatch.setattr(f"{__name__}.path_controller", make)
        log, _, _ = _run(monkeypatch, compiled, motor_scale=1e4)
        return log

    log_c, log_p = stiff(True), stiff(False)
    assert log_p.status == "diverged"
    assert (log_c.status, log_c.message, len(log_c.t)) == (log_p.status, log_p.message, len(log_p.t))
    np.testing.assert_array_equal(log_c.qpos, log_p.qpos)


class _ToSingular(_Switch):
    """A quiet hook: at t_switch the task point moves to u = 0.5 and the sub-task curls
    with three free coordinates that do not move that point (s2, s3, k2): the curl's
    3 x 3 system is exactly zero and its inverse raises LinAlgError."""

    def __call__(self, t: float, model: Any, data: Any, c: Any) -> int:
        from octarm_mj.control.subtasks import CurlSubtask

        self.calls += 1
        if t >= self.t_switch and c.u != 0.5:
            c.set_task_point(0.5)
            c.subtask = CurlSubtask(0.5, (0, 0, 0, 0, 0, 1.0), 5.0, fixed=(0, 3))
        return 1 if t >= self.t_switch else 0


@pytest.mark.parametrize("hooked", [True, False], ids=["python-step", "stretch"])
def test_a_raising_controller_step_ends_the_run_as_in_python(monkeypatch, capfd, hooked):
    """The compiled step raises in a Python step's control (the hook switches at 0.35 s)
    or in a stretch (no hook, the singular sub-task from the start): the run ends
    diverged at the same row with the Python loop's message, every row before kept, and
    nothing printed."""
    logs = []
    for compiled in (True, False):
        if not compiled:
            monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
        cfg = EpisodeConfig(scenario="grasp", seed=5, noise=NoiseSpec(snr_db=60.0))
        model = mujoco.MjModel.from_xml_string(build_mjcf(cfg.plant.arm, cfg.plant.segments, "arm"))
        data = mujoco.MjData(model)
        data.qpos[:] = qpos_from_q(model, cfg.plant.arm.q_rest, qpos=data.qpos)
        mujoco.mj_forward(model, data)
        path = ConfigPath(tuple(cfg.plant.arm.q_rest), tuple(Q_VIA), 0.0, 0.3)
        ctrl = path_controller(cfg, GRASP_GAINS, path, mass_prior=0.85, posture_gain=30.0)
        hook = _ToSingular(None, 0.35 - 1e-9 if hooked else 0.0)
        if not hooked:
            hook(0.0, model, data, ctrl)
        on_step = hook if hooked else None
        logs.append(mjsim.run_mujoco(model, data, ctrl, duration=0.5, snr_db=60.0, seed=5, on_step=on_step))
        monkeypatch.undo()
    log_c, log_p = logs
    assert log_p.status == "diverged" and "singular" in log_p.message
    assert (log_c.status, log_c.message, len(log_c.t)) == (log_p.status, log_p.message, len(log_p.t))
    assert len(log_c.t) == (350 if hooked else 0)  # the rows before the one that raised
    np.testing.assert_array_equal(log_c.qpos, log_p.qpos)
    assert capfd.readouterr().err == ""


def test_the_calibration_runs_compiled_and_identifies_the_same(monkeypatch):
    """The calibration's hook is quiet but at its switch: the identified stiffness is the
    Python loop's, bit for bit."""
    cfg = EpisodeConfig(
        scenario="grasp", seed=3, model=ModelErrors(bending=(1.0, 1.1, 1.0)), noise=NoiseSpec(snr_db=60.0)
    )
    times = dict(move_s=0.4, via_hold_s=0.2, via_move_s=0.3, hold_s=0.2)
    a = calibrate_stiffness(cfg, Q_START, gains=GRASP_GAINS, mass_prior=0.85, via=Q_VIA, **times)
    monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
    b = calibrate_stiffness(cfg, Q_START, gains=GRASP_GAINS, mass_prior=0.85, via=Q_VIA, **times)
    assert a.status == b.status == "ok"
    np.testing.assert_array_equal(a.rho, b.rho)


def _grasp(monkeypatch: pytest.MonkeyPatch, compiled: bool, cfg: EpisodeConfig) -> tuple[mjsim.MjLog, Any]:
    from octarm_mj.scenarios.grasp.scenario import run_grasp

    if not compiled:
        monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
    log, ev, _, _ = run_grasp(cfg)
    monkeypatch.undo()
    return log, ev


def _same_grasp(a: tuple[mjsim.MjLog, Any], b: tuple[mjsim.MjLog, Any]) -> None:
    (log_a, ev_a), (log_b, ev_b) = a, b
    assert log_a.status == log_b.status
    for name in LOG_FIELDS:
        np.testing.assert_array_equal(getattr(log_a, name), getattr(log_b, name), err_msg=name)
    np.testing.assert_array_equal(ev_a.contact_force, ev_b.contact_force)
    for name in (
        "phase", "contact_time", "contact_u", "wrap_deg", "wrap_touch_deg", "wrap_min_during_hold",
        "moved_before_wrap", "hold_max_disp", "max_penetration", "n_contacts",
    ):  # fmt: skip
        assert getattr(ev_a, name) == getattr(ev_b, name), name
    np.testing.assert_array_equal(ev_a.grip.grip_net_N, ev_b.grip.grip_net_N)


@pytest.mark.episode
@pytest.mark.parametrize(
    "cfg",
    [
        # a planned grasp (calibration, the integral on the measured pose) into its hold
        EpisodeConfig(
            scenario="grasp",
            timing=TimingSpec(duration=8.0),
            object=ObjectSpec(x=0.45, y=-0.15, radius=0.035),
        ),
        # the default grasp, whole: contact, wrap, hold test, the grip test's ramps
        EpisodeConfig(scenario="grasp", timing=TimingSpec(duration=None)),
    ],
    ids=["planned", "default"],
)
def test_a_compiled_grasp_is_the_python_grasp(monkeypatch, cfg):
    """The grasp's event hook inside the compiled stretches: the same log and the same
    event record (contacts, window, wrap, pushes, grip ramps) as the Python loop."""
    comp = _grasp(monkeypatch, True, cfg)
    py = _grasp(monkeypatch, False, cfg)
    _same_grasp(comp, py)
    assert comp[0].extra["compiled_rows"] > 0.9 * len(comp[0].t)


@pytest.mark.episode
def test_without_raw_contacts_the_grasp_reads_them_through_the_bindings(monkeypatch):
    """Where mjData's struct cannot be read (mjraw), every step runs in Python on the
    contacts the MuJoCo bindings give: the same grasp, bit for bit, as the compiled
    stretches on the raw struct (approach, contact, wrap and into the hold test)."""
    from octarm_mj.plant.mujoco.mjraw import RawContacts

    cfg = EpisodeConfig(scenario="grasp", timing=TimingSpec(duration=9.0))
    comp = _grasp(monkeypatch, True, cfg)
    monkeypatch.setattr(RawContacts, "make", staticmethod(lambda data: None))
    from octarm_mj.scenarios.grasp.scenario import run_grasp

    log, ev, _, _ = run_grasp(cfg)
    monkeypatch.undo()
    assert log.extra.get("compiled_rows", 0) < 0.5 * len(log.t) < comp[0].extra["compiled_rows"]
    _same_grasp(comp, (log, ev))
    assert ev.phase == 2 and ev.hold_max_disp > 0.0  # (in the hold test)


@pytest.mark.episode
def test_raw_contacts_read_what_the_bindings_read(monkeypatch):
    """mjraw's reader of mjData agrees with the bindings' views (data.contact, efc_force)
    at every step of the default grasp's approach and wrap, contacts or none, and its
    compiled count, positions and forces equal scenarios.contact.arm_contacts'."""
    from octarm_mj.plant.mujoco.mjraw import LAYOUTS, RawContacts, raw_arm_contacts
    from octarm_mj.scenarios.grasp import events
    from octarm_mj.scenarios.grasp.contact import arm_contacts

    seen = {"rows": 0, "contacts": 0}
    orig = events.GraspEvents._read_contacts

    def check(self, data):  # type: ignore[no-untyped-def]
        raw = RawContacts.make(data)
        if mujoco.__version__ not in LAYOUTS:
            assert raw is None
            return orig(self, data)
        assert raw is not None and raw.check()
        n, f = max(data.ncon, 1), self._filter
        p1, f1, p2, f2 = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3)), np.zeros(n)
        m1, d1 = raw_arm_contacts(
            raw.ncon, raw.contact, raw.efc_force, raw.lay, f.cylinder, f.arm, f.elliptic, p1, f1
        )
        m2, d2 = arm_contacts(self.model, data, f, p2, f2)
        assert (m1, d1) == (m2, d2)
        np.testing.assert_array_equal(p1[:m1], p2[:m2])
        np.testing.assert_array_equal(f1[:m1], f2[:m2])
        seen["rows"] += 1
        seen["contacts"] += m1 > 0
        return orig(self, data)

    monkeypatch.setattr(events.GraspEvents, "_read_contacts", check)
    monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
    from octarm_mj.scenarios.grasp.scenario import run_grasp

    run_grasp(EpisodeConfig(scenario="grasp", timing=TimingSpec(duration=6.0)))
    assert seen["rows"] == 6001 and seen["contacts"] > 50  # 88 rows with contacts


def test_a_ctrl_c_at_a_stretchs_return_keeps_its_rows(monkeypatch):
    """A Ctrl-C that lands as a compiled call returns (where it lands: the call itself
    cannot be interrupted) keeps the rows that call logged: the log ends at MuJoCo's
    last logged row, not a stretch earlier."""
    real = loop.Blocks._kernel
    calls = {"n": 0}

    def kernel(self, plan, hook, args):  # type: ignore[no-untyped-def]
        entry = real(self, plan, hook, args)

        def interrupting(*a):  # type: ignore[no-untyped-def]
            code = entry(*a)
            calls["n"] += 1
            if calls["n"] == 4:
                raise KeyboardInterrupt
            return code

        return interrupting

    monkeypatch.setattr(loop.Blocks, "_kernel", kernel)
    log, ctrl, _ = _run(monkeypatch, True)
    assert log.status == "interrupted"
    # calls: the warm-up (no rows), row 0 (the hook's), then stretches of 50 rows: the
    # 4th call ends at row 100 (without keeping its rows the log would end at row 50)
    assert len(log.t) == 1 + 2 * loop.MAX_BLOCK
    # every row kept was logged: finite, and the last one is the state MuJoCo stepped from
    for name in ("qpos", "qvel", "ctrl", "tau", "x_mj"):
        assert np.all(np.isfinite(getattr(log, name))), name
    assert np.all(np.diff(log.t) > 0)


@pytest.mark.episode
def test_a_compiled_carry_is_the_python_carry(monkeypatch):
    """The carry's approach and wrap run compiled (its COMPILED_PHASES), the carry itself
    step by step: the same log and metrics as the loop stepping in Python throughout."""
    from octarm_mj.scenarios.base import run_episode
    from octarm_mj.scenarios.grasp import scenario as grasp

    def run(compiled: bool) -> tuple[mjsim.MjLog, dict]:
        logs: list[mjsim.MjLog] = []
        orig = mjsim.run_mujoco

        def capture(*a: Any, **k: Any) -> mjsim.MjLog:
            logs.append(orig(*a, **k))
            return logs[-1]

        monkeypatch.setattr(grasp, "run_mujoco", capture)
        if not compiled:
            monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
        m = run_episode(EpisodeConfig(scenario="carry", timing=TimingSpec(duration=9.0)))
        monkeypatch.undo()
        return logs[-1], m

    (log_c, m_c), (log_p, m_p) = run(True), run(False)
    for name in LOG_FIELDS:
        np.testing.assert_array_equal(getattr(log_c, name), getattr(log_p, name), err_msg=name)
    assert 0.2 * len(log_c.t) < log_c.extra["compiled_rows"] < len(log_c.t)
    timing = ("wall", "realtime", "video", "plan")
    assert {k: str(v) for k, v in m_c.items() if not any(s in k for s in timing)} == {
        k: str(v) for k, v in m_p.items() if not any(s in k for s in timing)
    }
