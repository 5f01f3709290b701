"""The paper's task-space controller, eqs. (9)-(11) (:mod:`octarm_mj.control.law`), with its
trajectory, null-space sub-task, integral action, disturbance observer, stiffness
identification and vent. :meth:`TaskSpaceController.torque` runs them in one compiled
call (:mod:`octarm_mj.control.fused`); a trajectory or sub-task that is not one of this
package's (a user's callable) is evaluated in Python just before it and handed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from octarm_mj.control.adaptation import AdaptationGains, StiffnessAdaptation
from octarm_mj.control.fused import NON_FINITE_TORQUE, STATUS_OK, FusedPlan, status_message
from octarm_mj.control.gains import Gains
from octarm_mj.control.integral import TaskIntegral
from octarm_mj.control.law import pinv_terms, slots_of
from octarm_mj.control.observer import MomentumObserver, ObserverGains
from octarm_mj.control.subtasks import ZeroSubtask, subtask_dims
from octarm_mj.control.trajectory import trajectory_dims
from octarm_mj.control.vent import SectionGrip, SectionVent
from octarm_mj.model.dims import PLANAR
from octarm_mj.model.kinematics import split_u
from octarm_mj.model.params import ArmParams
from octarm_mj.util.validation import check_u, check_vec

__all__ = ["Gains", "TaskSpaceController", "ControllerState", "pinv_terms"]


class Trajectory(Protocol):
    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


class Subtask(Protocol):
    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...


@dataclass
class ControllerState:
    """What the controller computed at its last call (for logging)."""

    t: float = float("nan")
    x: np.ndarray = field(default_factory=lambda: np.full(PLANAR.n_task, np.nan))
    x_dot: np.ndarray = field(default_factory=lambda: np.full(PLANAR.n_task, np.nan))
    x_d: np.ndarray = field(default_factory=lambda: np.full(PLANAR.n_task, np.nan))
    e: np.ndarray = field(default_factory=lambda: np.full(PLANAR.n_task, np.nan))
    e_N: np.ndarray = field(default_factory=lambda: np.full(PLANAR.n_q, np.nan))
    sigma_min: float = float("nan")
    singular: bool = False
    u: float = 3.0


class TaskSpaceController:
    """Model-based task-space controller of Kapadia & Walker, eqs. (9)-(11).

    The same object drives the analytic plant and the MuJoCo plant: a plant only calls
    :meth:`torque` with its (estimated, possibly noisy) configuration and rate.

    Args:
        params: the controller's *model* of the arm (may differ from the plant).
        gains: Kp, Kv, K_N.
        trajectory: x_d(t) -> (x_d, xd_dot, xd_ddot).
        subtask: g(t, q, qd) -> (g, g_dot); default g = 0.
        u: material coordinate of the task point in [0, 3] (3 = tip).
        sigma_min: singular-value threshold below which damped least squares is used [-]
            (of J, or of J W^-1/2 with :meth:`set_task_weights`).
        lambda_max: maximum damping of the DLS inverse [-].
        compensate_gravity: add the model's G(q) to eq. (10) (it is part of eq. (4)).
        compensate_damping: add the model's D(q) qd (eq. (4) has no damping; a model that
            has it should cancel it).
        lookahead: evaluate the law at the state predicted this far ahead [s] from the
            measured one with the last commanded acceleration (q + qd h + qdd h^2/2,
            qd + qdd h, t + h). With a zero-order hold of period T, h = T/2 makes the held
            torque right at mid-step, which removes the O(T) bias that the hold otherwise
            puts on the slow null-space loop (see README, "Deviations"). 0 = plain law.
        observer: if given, a generalized-momentum disturbance observer
            (:mod:`octarm_mj.control.observer`) estimates what the model gets wrong, d_hat (6,),
            and the law applies tau_(10) - d_hat (not in the paper; README, "Deviations").
            Needs lookahead = 0.
        adaptation: if given, the model's stiffness (EI and K_a per section) is identified
            online (:mod:`octarm_mj.control.adaptation`) and eq. (10) uses the estimate (not in
            the paper; README, "Deviations"). Needs lookahead = 0.
    """

    def __init__(
        self,
        params: ArmParams,
        gains: Gains,
        trajectory: Trajectory,
        subtask: Subtask | None = None,
        *,
        u: float = 3.0,
        sigma_min: float = 0.02,
        lambda_max: float = 0.05,
        compensate_gravity: bool = True,
        compensate_damping: bool = True,
        lookahead: float = 0.0,
        observer: ObserverGains | None = None,
        adaptation: AdaptationGains | None = None,
    ) -> None:
        if not isinstance(params, ArmParams):
            raise ValueError(f"params must be an ArmParams, got {type(params).__name__}")
        if not (math.isfinite(sigma_min) and sigma_min > 0):
            raise ValueError(f"sigma_min must be > 0, got {sigma_min!r}")
        if not (math.isfinite(lambda_max) and lambda_max > 0):
            raise ValueError(f"lambda_max must be > 0, got {lambda_max!r}")
        self.params = params
        self.dims = dims = params.dims
        self._slots = slots_of(dims.n_task, dims.n_q)
        self.set_gains(gains)  # validates; sets gains, _kp, _kv, _kn, integral (off)
        self.trajectory: Trajectory = trajectory
        self.subtask: Subtask = subtask if subtask is not None else ZeroSubtask()
        self.sigma_min = float(sigma_min)
        self.lambda_max = float(lambda_max)
        self.compensate_gravity = bool(compensate_gravity)
        self.compensate_damping = bool(compensate_damping)
        if not (math.isfinite(lookahead) and lookahead >= 0):
            raise ValueError(f"lookahead must be >= 0 [s], got {lookahead!r}")
        self.lookahead = float(lookahead)
        if observer is not None and not isinstance(observer, ObserverGains):
            raise ValueError(f"observer must be an ObserverGains or None, got {type(observer).__name__}")
        if observer is not None and self.lookahead > 0:
            raise ValueError("the disturbance observer needs lookahead = 0")
        self.observer = MomentumObserver(observer, dims) if observer is not None and observer.active else None
        self._obs = np.zeros(3 * dims.n_q)
        if adaptation is not None and not isinstance(adaptation, AdaptationGains):
            raise ValueError(
                f"adaptation must be an AdaptationGains or None, got {type(adaptation).__name__}"
            )
        if adaptation is not None and self.lookahead > 0:
            raise ValueError("the stiffness adaptation needs lookahead = 0")
        self.adaptation = (
            StiffnessAdaptation(params.arrays, adaptation, dims) if adaptation is not None else None
        )
        self._tau = np.zeros(dims.n_q)
        self._info = np.zeros(self._slots.size)
        self._qdd_cmd = np.zeros(dims.n_q)
        self.n_singular = 0
        self.n_calls = 0
        self._vent: SectionVent | SectionGrip | None = None  # (one section override at a time)
        self.compiled = True  # run torque() as one compiled call where the components allow
        self.used_compiled = False  # whether the last torque() call did
        self._plan_key: tuple = ()
        self._plan_objs: tuple = ()
        self._fused: FusedPlan | None = None
        self._w: np.ndarray | None = None  # the task inverse's metric W (None: J+)
        self._winv = np.ones(dims.n_q)
        m = dims.n_task
        self.state = ControllerState(
            x=np.full(m, np.nan), x_dot=np.full(m, np.nan), x_d=np.full(m, np.nan), e=np.full(m, np.nan),
            e_N=np.full(dims.n_q, np.nan),
        )  # fmt: skip
        self.set_task_point(u)

    @property
    def task_weights(self) -> np.ndarray | None:
        """The metric W (n,) of the task inverse, or None: the Euclidean J+ of eq. (27)."""
        return None if self._w is None else self._w.copy()

    def set_task_weights(self, weights: Any | None) -> None:
        """Use the W-weighted right inverse J_W^# = W^-1 J^T (J W^-1 J^T)^-1 (W diagonal,
        (6,), large = move less) in place of eq. (27)'s J+ throughout eqs. (9)-(11), from
        the next :meth:`torque` call; None restores J+ (not in the paper; README,
        "Deviations"). The task loop still obeys eq. (16) exactly (Theorem 1), and e_N
        eq. (20) with P_W = I - J_W^# J; Theorem 2's Lyapunov function becomes
        e_N^T W e_N / 2 (P_W is W-orthogonal, not symmetric), so with K_N = k I the
        W-norm of e_N decays as e^(-k t). Only the split of a task correction among the
        six coordinates changes (with lengths weighted 100 and curvatures 1, a 1 cm
        length change costs as much as a 0.1 1/m curvature change). W's overall scale
        does not change J_W^#, but the damped least squares then acts on J W^-1 J^T:
        ``sigma_min`` compares with the smallest singular value of J W^-1/2."""
        if weights is None:
            self._w = None
            self._winv = np.ones(self.dims.n_q)
            return
        w = check_vec(weights, self.dims.n_q, "task weights")
        if np.any(w <= 0):
            raise ValueError(f"task weights must be > 0, got {w.tolist()}")
        self._w = w.copy()
        self._winv = 1.0 / w

    def set_gains(self, gains: Gains) -> None:
        """Replace Kp, Kv, K_N (e.g. stiffer for a phase); an integral action set with
        :meth:`set_integral` is removed (set it again for the new gains)."""
        if not isinstance(gains, Gains):
            raise ValueError(f"gains must be a Gains, got {type(gains).__name__}")
        gains.check_dims(self.dims)
        self.gains = gains
        self._kp = np.asarray(gains.kp)
        self._kv = np.asarray(gains.kv)
        self._kn = np.asarray(gains.kn)
        self.integral: TaskIntegral | None = None  # task-space integral action (off)

    def set_integral(self, ki: Any, *, limit: Any, measured: bool = False, anti_windup: bool = False) -> None:
        """Add integral action on the task-space error to eq. (10) (not in the paper;
        README, "Deviations"), or remove it with ``ki = 0``: see
        :class:`~octarm_mj.control.integral.TaskIntegral` (ki [1/s^3], limit [m, m, rad];
        ``measured``: on the measured pose the MuJoCo loop supplies; ``anti_windup``: no
        growth while the MuJoCo loop reports a motor clipped)."""
        integ = TaskIntegral(ki, limit, self._kp, self._kv, measured=measured, anti_windup=anti_windup)
        self.integral = integ if integ.active else None

    def set_vent(
        self,
        section: int | None,
        *,
        bend_s: float = 1.5,
        axial_s: float = 1.5,
        axial_after_s: float | None = None,
    ) -> None:
        """From the next :meth:`torque` call, vent ``section`` (0-2): its bending moment
        ramps to zero over ``bend_s`` [s], its axial force over ``axial_s`` [s] from
        ``axial_after_s`` [s] on (default: after the moment's ramp)
        (:class:`~octarm_mj.control.vent.SectionVent`; not in the paper). Eq. (10) is computed as
        usual (its task acceleration spread over all six coordinates) and the section's
        two forces are then overwritten, so its motion is a disturbance to the task point
        (which moves with it if it lies in that section). ``None`` stops venting. A
        section held by :meth:`set_grip` vents from the grip's moment."""
        g = self._vent
        held = g.moment if isinstance(g, SectionGrip) and g.section == section and g.t0 is not None else None
        self._vent = (
            None
            if section is None
            else SectionVent(
                section, bend_s=bend_s, axial_s=axial_s, axial_after_s=axial_after_s, from_moment=held,
                dims=self.dims,
            )
        )  # fmt: skip

    def set_grip(self, section: int | None, *, moment: float, ramp_s: float = 0.3) -> None:
        """From the next :meth:`torque` call, hold ``section``'s bending motor at
        ``moment`` [N m] (reached over ``ramp_s`` [s] from the law's value), its axial force
        left to the law (:class:`~octarm_mj.control.vent.SectionGrip`; not in the paper): a
        grip of a stated moment, inside the motor's capacity, instead of one the
        null-space loop sets. It replaces a vent (and a vent set later replaces it, from
        the moment it holds then). Eq. (10) is computed as usual and the section's bending
        force overwritten, a disturbance to the task point. ``None`` ends it."""
        self._vent = (
            None if section is None else SectionGrip(section, moment=moment, ramp_s=ramp_s, dims=self.dims)
        )

    @property
    def u(self) -> float:
        """Material coordinate of the task point [-] (3 = tip)."""
        return self._u

    def set_task_point(self, u: float) -> None:
        """Move the task point to material coordinate u in [0, 3] (e.g. a contact point)."""
        uv, scalar = check_u(u)
        if not scalar:
            raise ValueError(f"u must be a scalar, got {u!r}")
        self._u = float(uv[0])
        self._sec, self._f = split_u(self._u)

    def torque(self, t: float, q: Any, qd: Any) -> np.ndarray:
        """Generalized force tau (n,) [N for the lengths, N m^2 for the curvatures] of eq. (10).

        The step is one compiled call (:mod:`octarm_mj.control.fused`). A trajectory or
        sub-task that is not one of this package's (or, with :attr:`compiled` off, each)
        is called from Python first, at the time and state the step works on, and its
        values handed in; :attr:`used_compiled` says whether the whole step was compiled.

        Args:
            t: time [s]. q: (n,) configuration [m, 1/m]. qd: (n,) its rate.

        Raises:
            ValueError: q or qd not finite / wrong shape / non-positive lengths.
        """
        qv = np.asarray(q, dtype=float)
        qdv = np.asarray(qd, dtype=float)
        n = self.dims.n_q
        if qv.shape != (n,) or qdv.shape != (n,):
            check_vec(q, n, "q")
            check_vec(qd, n, "qd")
        plan = self._plan()
        self.used_compiled = plan.compiled
        t = float(t)
        qv = np.ascontiguousarray(qv)
        qdv = np.ascontiguousarray(qdv)
        if not plan.compiled:
            self._give(plan, t, qv, qdv)
        status = plan.step(t, qv, qdv, predict=self.n_calls > 0)
        if status not in (STATUS_OK, NON_FINITE_TORQUE):
            raise ValueError(status_message(self, status, t, qv, qdv))
        if self.lookahead > 0.0 and self.n_calls > 0:
            t = t + self.lookahead
        self.record_step(t, plan.xd[0], plan.e)
        if status == NON_FINITE_TORQUE:
            raise FloatingPointError(status_message(self, status, t, qv, qdv))
        return self._tau.copy()

    def _plan(self) -> FusedPlan:
        objs = (
            self.trajectory, self.subtask, self.integral, self._vent, self.observer, self.adaptation,
            self.params, self._kp, self._kv, self._kn, self._u, self.sigma_min, self.lambda_max,
            self.compensate_gravity, self.compensate_damping, self.lookahead, self._winv,
        )  # fmt: skip
        key = (*map(id, objs), self.compiled)
        if key != self._plan_key:
            _check_dims(self.trajectory, self.subtask, self.dims)
            self._plan_key = key
            self._plan_objs = objs  # keeps the ids valid
            self._fused = FusedPlan.build(self, given=not self.compiled)
        assert self._fused is not None
        return self._fused

    def _give(self, plan: FusedPlan, t: float, qv: np.ndarray, qdv: np.ndarray) -> None:
        """Evaluate, in Python, the pieces the compiled step is given (a trajectory or
        sub-task that is not one of this package's, or each with ``compiled`` off) at
        the time and state the step works on (with the lookahead's prediction)."""
        bad, tp, qp, qdp = plan.given_state(t, qv, qdv, predict=self.n_calls > 0)
        if bad != 0:
            return  # (the step reports it)
        x = self.trajectory(tp) if plan.traj_given else None
        g = self.subtask(tp, qp, qdp) if plan.sub_given else None
        plan.give(x, g)

    def compiled_plan(self) -> FusedPlan | None:
        """The compiled step's plan of the current components (:class:`FusedPlan`, its
        :attr:`~FusedPlan.args` what :func:`~octarm_mj.control.fused.fused_kernel` takes),
        or None where a component needs the Python path or ``compiled`` is off. A caller
        that runs the step itself (the MuJoCo loop's stretches) records each call with
        :meth:`record_step`."""
        plan = self._plan() if self.compiled else None
        return plan if plan is not None and plan.compiled else None

    @property
    def last_torque(self) -> np.ndarray:
        """A copy of the last step's tau (n,) [N, N m^2]."""
        return self._tau.copy()

    @property
    def last_step_singular(self) -> bool:
        """Whether the last step was near a singularity (damped least squares)."""
        return bool(self._info[self._slots.lambda2] > 0.0)

    def record_step(self, t: float, xd: np.ndarray, e: np.ndarray) -> None:
        """Record one step at controller time t [s], with its desired pose xd (m,) and
        error e (m,): the call counts and ``state`` (a caller that runs the step through
        :meth:`compiled_plan` itself records it here, as :meth:`torque` does)."""
        info, sl, m = self._info, self._slots, self.dims.n_task
        singular = info[sl.lambda2] > 0.0
        self.n_calls += 1
        if singular:
            self.n_singular += 1
        st = self.state
        st.t = t
        # one copy, viewed per field
        snap = np.concatenate((info[sl.x : sl.e], xd, e, info[sl.en : sl.sigma]))
        st.x, st.x_dot, st.x_d, st.e, st.e_N = (
            snap[:m],
            snap[m : 2 * m],
            snap[2 * m : 3 * m],
            snap[3 * m : 4 * m],
            snap[4 * m :],
        )
        st.sigma_min = float(info[sl.sigma])
        st.singular = bool(singular)
        st.u = self._u

    def applied(self, tau: Any) -> None:
        """Tell the observer the generalized force the plant really applied (n,) [N, N m^2]
        during the coming period (after actuator limits and delay); without this call it
        assumes the torque it commanded."""
        if self.observer is not None:
            self.observer.applied(np.asarray(tau, float))
        if self.adaptation is not None:
            self.adaptation.applied(np.asarray(tau, float))

    @property
    def wants_applied(self) -> bool:
        """Whether :meth:`applied` is used (an observer or an adaptation is on)."""
        return self.observer is not None or self.adaptation is not None


def _check_dims(traj: Any, sub: Any, dims: Any) -> None:
    """A ValueError where one of the package's trajectories or sub-tasks was built for
    another task or joint dimension than the arm's (before the compiled step would read
    past its arrays)."""
    for what, (m, n) in [
        ("trajectory", trajectory_dims(traj)),
        *(("sub-task", d) for d in subtask_dims(sub)),
    ]:
        if (m is not None and m != dims.n_task) or (n is not None and n != dims.n_q):
            raise ValueError(
                f"the {what} is for m = {m}, n = {n}; the arm has m = {dims.n_task}, n = {dims.n_q}"
            )
