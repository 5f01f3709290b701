"""The controller's compiled step (octarm_mj.control.fused) with its trajectory and
sub-task evaluated inside it, against the same step given them from Python.

``TaskSpaceController.torque`` runs the step as one compiled call; a trajectory or
sub-task that is not one of the package's (or each, with ``compiled`` off) is called
from Python through its face and its values handed in. The faces call the same kernels,
so the torques must agree exactly; the tests allow 1e-12 (relative to the torque's
largest entry) and report the worst difference. Each step is checked from the same
state: a deep copy of the controller is given its pieces from Python, the controller
itself evaluates them compiled, and their torques, logged state and component states are
compared.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from octarm_mj.control.adaptation import AdaptationGains
from octarm_mj.control.controller import TaskSpaceController
from octarm_mj.control.gains import Gains
from octarm_mj.control.observer import ObserverGains
from octarm_mj.control.subtasks import CurlSubtask, PostureSubtask, SumSubtask, WeightedSubtask
from octarm_mj.control.trajectory import ConfigPath, HoldPose, MinJerk, PaperPath, ShiftedPath
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import simulate

TOL = 1e-12
P = ArmParams()
Q0 = np.array([0.2772, 0.2428, 0.2422, 0.9421, -0.1067, -0.9712])  # reaches PaperPath()(0)
_torque = TaskSpaceController.torque


def _states(c: TaskSpaceController) -> list[np.ndarray]:
    out = [c._info, c._obs, c._qdd_cmd, c.state.x_d, c.state.e]
    parts = c.subtask.parts if isinstance(c.subtask, SumSubtask) else (c.subtask,)
    for comp in (c.integral, c.observer, c._vent, c.trajectory, *parts):
        st = getattr(comp, "state", None)
        if isinstance(st, np.ndarray):
            out.append(st)
    if c.adaptation is not None:
        out += [c.adaptation.rho, c.adaptation.state, c.adaptation.observer.state]
    return out


class Shadow:
    """Replaces torque(): each call runs the Python path on a deep copy and the compiled
    path on the controller, and records the worst difference."""

    def __init__(self) -> None:
        self.worst = 0.0
        self.calls = 0
        self.compiled_calls = 0

    def __call__(self, ctrl: TaskSpaceController, t, q, qd) -> np.ndarray:
        ref = copy.deepcopy(ctrl)
        ref.compiled = False
        tau_ref = _torque(ref, t, q, qd)
        tau = _torque(ctrl, t, q, qd)
        self.calls += 1
        self.compiled_calls += ctrl.used_compiled
        scale = max(float(np.max(np.abs(tau_ref))), 1e-9)
        self.worst = max(self.worst, float(np.max(np.abs(tau - tau_ref))) / scale)
        for a, b in zip(_states(ctrl), _states(ref), strict=True):
            np.testing.assert_array_equal(np.nan_to_num(a, nan=-7.0), np.nan_to_num(b, nan=-7.0))
        return tau


def _case(name: str):
    """(controller, on_step hook, duration [s]) of each combination of components."""
    x0 = PaperPath()(0.0)[0]
    if name == "paper+weighted+observer":
        c = TaskSpaceController(
            P, Gains(), PaperPath(), WeightedSubtask(PaperPath(), 3.0, Q0), observer=ObserverGains(50.0, 0.5)
        )
        return c, None, 0.6
    if name == "config+weighted+adaptation":
        q1 = Q0 + np.array([0.0, 0.0, 0.0, 0.1, 0.1, -0.1])
        path = ConfigPath(tuple(Q0), tuple(q1), 0.05, 0.4)
        c = TaskSpaceController(
            P, Gains(), path, WeightedSubtask(path, 3.0, path, gain=2.0), adaptation=AdaptationGains()
        )
        return c, None, 0.6
    if name == "hold+curl+weights+integral+vent":
        c = TaskSpaceController(P, Gains(), HoldPose(tuple(pose(Q0, 2.5))), u=2.5)
        c.subtask = CurlSubtask(2.5, (0, 0, 0, 0, 0, 1.0), -3.0, fixed=(2,), ramp=4.0, hold=(Q0, 1.0))
        c.set_integral(20.0, limit=0.05)

        def vent(t, q, qd, ctrl):
            if abs(t - 0.15) < 1e-9:
                ctrl.set_task_weights((100.0, 100.0, 100.0, 1.0, 1.0, 1.0))  # the wrap's
            if abs(t - 0.3) < 1e-9:
                ctrl.set_vent(2, bend_s=0.1, axial_s=0.1)

        return c, vent, 0.6
    if name == "shifted+sum(curl, weighted, posture)":
        path = ShiftedPath(MinJerk(tuple(x0), tuple(x0 + [0.01, 0.02, 0.0]), 0.0, 0.5), 0.005)
        curl = CurlSubtask(3.0, (0, 0, 0, 0, 0, 1.0), -1.5, fixed=(2,))
        posture = PostureSubtask(tuple(Q0), (0.5, 0.5, 0.0, 0.5, 0.5, 0.0), max_rate=0.05)
        weighted = WeightedSubtask(path, 3.0, Q0, gain=0.0)
        c = TaskSpaceController(P, Gains(), path, SumSubtask(curl, weighted, posture))

        def steer(t, q, qd, ctrl):
            if round(t * 1000) % 100 == 50:
                ctrl.trajectory.steer(t, np.array([0.02, -0.03]) * np.sin(40 * t))

        return c, steer, 0.6
    if name == "paper+posture+lookahead":
        c = TaskSpaceController(
            P, Gains(), PaperPath(), PostureSubtask(tuple(Q0), (1.0,) * 6), lookahead=5e-4
        )
        return c, None, 0.4
    raise ValueError(name)


CASES = [
    "paper+weighted+observer",
    "config+weighted+adaptation",
    "hold+curl+weights+integral+vent",
    "shifted+sum(curl, weighted, posture)",
    "paper+posture+lookahead",
]


@pytest.mark.episode
@pytest.mark.parametrize("name", CASES)
def test_compiled_step_equals_python_path_on_the_analytic_plant(name, monkeypatch):
    ctrl, hook, duration = _case(name)
    shadow = Shadow()
    monkeypatch.setattr(TaskSpaceController, "torque", lambda self, t, q, qd: shadow(self, t, q, qd))
    log = simulate(P, ctrl, Q0, duration=duration, snr_db=60.0, seed=3, on_step=hook)
    assert log.status == "ok", log.message
    assert shadow.calls >= 0.99 * duration / 1e-3
    assert shadow.compiled_calls == shadow.calls  # every component compiled
    assert shadow.worst <= TOL


@pytest.mark.parametrize("name", CASES)
def test_compiled_and_python_controllers_run_apart_give_the_same_run(name):
    # Two controllers built alike, one compiled and one on the Python path, each in its
    # own closed loop and never synchronised: the runs are identical.
    logs = []
    for compiled in (True, False):
        ctrl, hook, duration = _case(name)
        ctrl.compiled = compiled
        logs.append(simulate(P, ctrl, Q0, duration=duration, snr_db=60.0, seed=3, on_step=hook))
    for field in ("tau", "q", "qd", "e", "e_N"):
        np.testing.assert_array_equal(getattr(logs[0], field), getattr(logs[1], field), err_msg=field)


def test_a_sub_task_attribute_set_later_reaches_the_kernel():
    # The grasp sets the curl's hold posture when the wrap ends; the compiled kernel
    # must see it exactly as a sub-task built with it.
    q, qd = Q0 + 0.01, np.full(6, 0.02)
    qh, hg = Q0 - 0.02, np.array([1.0, 2.0, 3.0, 4.0, 5.0, 0.0])
    late = CurlSubtask(2.5, (0, 0, 0, 0, 0, 1.0), -3.0, fixed=(2,), gain=2.0)
    late.q_hold, late.hold_gain = qh, hg
    late.target = -2.0
    built = CurlSubtask(2.5, (0, 0, 0, 0, 0, 1.0), -2.0, fixed=(2,), gain=2.0, hold=(qh, hg))
    for a, b in zip(late(0.1, q, qd), built(0.1, q, qd), strict=True):
        np.testing.assert_array_equal(a, b)
    w_late = WeightedSubtask(PaperPath(), 3.0, Q0)
    w_late.gain = np.full(6, 3.0)
    w_built = WeightedSubtask(PaperPath(), 3.0, Q0, gain=3.0)
    for a, b in zip(w_late(0.1, q, qd), w_built(0.1, q, qd), strict=True):
        np.testing.assert_array_equal(a, b)


def test_bound_parts_cannot_be_rebound_or_edited_in_place():
    # What the compiled step binds refuses to be replaced (it would silently detach), and
    # a parameter array that only reaches the kernel by assignment refuses in-place writes.
    curl = CurlSubtask(2.5, (0, 0, 0, 0, 0, 1.0), -3.0, fixed=(2,))
    weighted = WeightedSubtask(PaperPath(), 3.0, Q0)
    shifted = ShiftedPath(PaperPath(), 0.01)
    ctrl = TaskSpaceController(
        P, Gains(), PaperPath(), adaptation=AdaptationGains(), observer=ObserverGains(10.0)
    )
    ctrl.set_integral(1.0, limit=0.01)
    ctrl.set_vent(2)
    rebinds = [
        (curl, "state"), (curl, "drive"), (weighted, "trajectory"), (weighted, "path"),
        (SumSubtask(curl, weighted), "parts"), (shifted, "base"), (shifted, "limit"), (shifted, "state"),
        (ctrl.adaptation, "rho"), (ctrl.adaptation, "frozen"), (ctrl.adaptation, "observer"),
        (ctrl.observer, "state"), (ctrl.integral, "state"), (ctrl._vent, "bend_s"),
    ]  # fmt: skip
    for obj, name in rebinds:
        with pytest.raises(AttributeError, match=name):
            setattr(obj, name, getattr(obj, name))
    for arr in (curl.hold_gain, curl.q_hold, weighted.gain, weighted.q_target):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    with pytest.raises(ValueError, match="max_rate"):
        curl.max_rate = -1.0
    ctrl.adaptation.rho[:] = 1.1  # in place: fine, and the compiled step sees it
    ctrl.adaptation.frozen[:] = True


def test_a_right_nested_sum_runs_the_python_path():
    # a + (b + c) is not (a + b) + c to the last bit: such a sum is not flattened.
    a, b = PostureSubtask(tuple(Q0), (1.0,) * 6), WeightedSubtask(PaperPath(), 3.0, Q0)
    left = TaskSpaceController(P, Gains(), PaperPath(), SumSubtask(SumSubtask(a, b), a))
    right = TaskSpaceController(P, Gains(), PaperPath(), SumSubtask(a, SumSubtask(b, a)))
    left.torque(0.1, Q0, np.zeros(6))
    right.torque(0.1, Q0, np.zeros(6))
    assert left.used_compiled and not right.used_compiled


def test_lookahead_after_a_refused_first_call_matches_the_python_path():
    qd = np.full(6, 0.01)
    taus = []
    for compiled in (True, False):
        c = TaskSpaceController(
            P, Gains(), PaperPath(), PostureSubtask(tuple(Q0), (1.0,) * 6), lookahead=5e-4
        )
        c.compiled = compiled
        with pytest.raises(ValueError, match="non-finite"):
            c.torque(0.0, np.r_[Q0[:5], np.nan], qd)
        taus.append([c.torque(0.001, Q0, qd), c.torque(0.002, Q0 + 1e-4, qd)])
    np.testing.assert_array_equal(np.array(taus[0]), np.array(taus[1]))


def test_frozen_components_keep_their_dataclass_fields():
    # params is not a field: asdict, replace and equality see the component's own fields.
    from dataclasses import asdict, replace

    comps = [PaperPath(), HoldPose((0.7, 0.1, 0.0)), MinJerk((0.5, 0, 0), (0.6, 0, 0), 0.0, 1.0)]
    comps += [ConfigPath(tuple(Q0), tuple(Q0), 0.0, 1.0), PostureSubtask(tuple(Q0), (1.0,) * 6)]
    for comp in comps:
        again = type(comp)(**asdict(comp))
        assert again == comp and replace(comp) == comp
        np.testing.assert_array_equal(again.params, comp.params)


def test_a_python_trajectory_runs_the_python_path():
    # Any callable still works: the controller falls back to calling it from Python.
    paper = PaperPath()
    ctrl = TaskSpaceController(P, Gains(), lambda t: paper(t), WeightedSubtask(PaperPath(), 3.0, Q0))
    ref = TaskSpaceController(P, Gains(), PaperPath(), WeightedSubtask(PaperPath(), 3.0, Q0))
    qd = np.full(6, 0.01)
    a = ctrl.torque(0.1, Q0, qd)
    assert not ctrl.used_compiled
    b = ref.torque(0.1, Q0, qd)
    assert ref.used_compiled
    np.testing.assert_array_equal(a, b)


def test_replacing_a_component_rebuilds_the_compiled_step():
    ctrl = TaskSpaceController(P, Gains(), PaperPath(), WeightedSubtask(PaperPath(), 3.0, Q0))
    qd = np.zeros(6)
    ctrl.torque(0.0, Q0, qd)
    plan = ctrl._fused
    ctrl.torque(0.001, Q0, qd)
    assert ctrl._fused is plan  # unchanged components: the same plan
    ctrl.trajectory = HoldPose(tuple(pose(Q0, 3.0) + [0.01, 0.0, 0.0]))
    moved = ctrl.torque(0.002, Q0, qd)
    assert ctrl._fused is not plan
    ref = TaskSpaceController(P, Gains(), HoldPose(tuple(pose(Q0, 3.0) + [0.01, 0.0, 0.0])), ctrl.subtask)
    ref.compiled = False
    np.testing.assert_allclose(moved, ref.torque(0.002, Q0, qd), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "q, message",
    [
        (np.r_[Q0[:5], np.nan], "non-finite state"),
        (np.r_[-0.1, Q0[1:]], "non-positive section length"),
    ],
)
def test_compiled_step_refuses_bad_states_like_the_python_path(q, message):
    for compiled in (True, False):
        ctrl = TaskSpaceController(P, Gains(), PaperPath())
        ctrl.compiled = compiled
        with pytest.raises(ValueError, match=message):
            ctrl.torque(0.0, q, np.zeros(6))


def test_compiled_observer_refuses_time_going_backwards():
    for compiled in (True, False):
        ctrl = TaskSpaceController(P, Gains(), PaperPath(), observer=ObserverGains(50.0))
        ctrl.compiled = compiled
        ctrl.torque(0.01, Q0, np.zeros(6))
        ctrl.torque(0.02, Q0, np.zeros(6))
        with pytest.raises(ValueError, match="observer time went backwards: 0.02 -> 0.01 s"):
            ctrl.torque(0.01, Q0, np.zeros(6))


@pytest.mark.episode
def test_a_whole_grasp_compiled_equals_python(monkeypatch):
    # The default grasp on MuJoCo (approach with the stiffness identification, contact,
    # wrap with the curl, integral action on the measured pose, the hold test), every
    # control step checked.
    from octarm_mj.plant.mujoco import stretches as loop
    from octarm_mj.scenarios.config import EpisodeConfig
    from octarm_mj.scenarios.grasp.scenario import run_grasp

    shadow = Shadow()
    monkeypatch.setattr(TaskSpaceController, "torque", lambda self, t, q, qd: shadow(self, t, q, qd))
    # every step through torque(): the loop without its compiled stretches
    monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
    log, ev, _, _ = run_grasp(EpisodeConfig(scenario="grasp", grip_test=False))
    assert log.status in ("ok", "stopped"), log.message
    assert ev.t_hold_end is not None  # the hold test ran to its end
    assert shadow.compiled_calls == shadow.calls > 10000
    assert shadow.worst <= TOL


def _arg_types(ctrl: TaskSpaceController) -> list[tuple]:
    return [(a.dtype.str, a.ndim, a.flags.writeable) for a in ctrl._fused.args if isinstance(a, np.ndarray)]


def test_a_copied_controller_binds_the_same_array_types():
    # The loop warms the compiled step up on a deep copy of the controller; the copy must
    # pass the kernel arrays of the same types (dtype, rank, writability), or the warm-up
    # compiles a second specialization the loop never uses.
    ctrl = TaskSpaceController(
        P,
        Gains(),
        PaperPath(),
        WeightedSubtask(PaperPath(), 3.0, Q0),
        adaptation=AdaptationGains(),
    )
    ctrl.torque(0.0, Q0, np.zeros(6))
    for twin in (copy.deepcopy(ctrl), copy.deepcopy(copy.deepcopy(ctrl))):
        twin.torque(0.0, Q0, np.zeros(6))
        assert twin._fused is not ctrl._fused
        assert _arg_types(twin) == _arg_types(ctrl)


def test_capture_unraisable_keeps_this_threads_and_forwards_the_rest():
    """The compiled stretches catch what the step raises through sys.unraisablehook
    (fused.capture_unraisable): only the capturing thread's exceptions are kept; another
    thread's, and any after the block, reach the hook that was there before."""
    import sys
    import threading
    from types import SimpleNamespace

    from octarm_mj.control.fused import capture_unraisable

    seen: list = []
    before = sys.unraisablehook
    sys.unraisablehook = lambda u: seen.append(u.exc_value)
    try:

        def fire(msg: str) -> None:
            sys.unraisablehook(SimpleNamespace(exc_value=ValueError(msg)))

        mine: list = []
        with capture_unraisable(mine):
            fire("inside")
            other = threading.Thread(target=fire, args=("other thread",))
            other.start()
            other.join()
        fire("after")
    finally:
        sys.unraisablehook = before
    assert [str(e) for e in mine] == ["inside"]
    assert [str(e) for e in seen] == ["other thread", "after"]
