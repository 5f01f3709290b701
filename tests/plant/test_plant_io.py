"""The MuJoCo loop's compiled per-step kernels give exactly what numpy gives: the
estimator, sensor noise and actuator map (:class:`PlantIO` and the public functions over
the same kernels, ``estimate``, ``ctrl_from_tau``, ``tau_from_ctrl``, against numpy's
sums and products written out here; ``awgn``), and the arm-cylinder
contact pass (``arm_contacts`` against ``contact_arrays`` + ``normal_forces``, for both
friction cones), the observer and identification updates against numpy versions, and 4 s
of the default grasp run through the compiled loop against the same run through the
Python path (these functions). Exact equality, not a tolerance: reassociating one product
in the reference already fails the last test.
"""

from __future__ import annotations

import numpy as np
import pytest

import octarm_mj  # noqa: F401  (first: sets MUJOCO_GL before mujoco is imported)

# isort: split
import mujoco

from octarm_mj.plant.common import awgn
from octarm_mj.plant.mujoco.hardware import arm_index, ctrl_from_tau, estimate, qpos_from_q, tau_from_ctrl
from octarm_mj.plant.mujoco.mjcf import build_mjcf
from octarm_mj.plant.mujoco.plant_io import PlantIO
from octarm_mj.scenarios.grasp.contact import ContactFilter, arm_contacts, contact_arrays, normal_forces
from octarm_mj.scenarios.specs import TimingSpec


def _model(segments: int) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(build_mjcf(segments=segments))


def _estimate_numpy(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """q-hat and its rate with numpy: s = L0 + sum of slides, k = sum of hinges / s."""
    ix = arm_index(model)
    s = ix.rest_length + data.qpos[ix.slide_qpos].sum(axis=1)
    th = data.qpos[ix.hinge_qpos].sum(axis=1)
    sd = data.qvel[ix.slide_dof].sum(axis=1)
    thd = data.qvel[ix.hinge_dof].sum(axis=1)
    k = th / s
    return np.concatenate([s, k]), np.concatenate([sd, (thd - k * sd) / s])


def _ctrl_numpy(q: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Virtual work with numpy: m = tau_k / s, f = tau_s - m k."""
    m = tau[3:] / q[:3]
    return np.concatenate([tau[:3] - m * q[3:], m])


def _applied_numpy(q: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.concatenate([c[:3] + c[3:] * q[3:], c[3:] * q[:3]])


@pytest.mark.parametrize("segments", [2, 10, 20])
@pytest.mark.parametrize("snr", [None, 60.0, 20.0])
def test_plant_io_equals_estimate_awgn_and_the_actuator_map(segments, snr):
    model = _model(segments)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(segments)
    io = PlantIO(model, snr_db=snr, seed=7)
    ref_rng = np.random.default_rng(7)
    for _ in range(1500):  # more than one block of pre-drawn noise
        q = np.array([0.3, 0.25, 0.2, 0.0, 0.0, 0.0]) + rng.normal(0, [0.02] * 3 + [2.0] * 3)
        data.qpos[:] = qpos_from_q(model, q) + rng.normal(0, 1e-3, model.nq)
        data.qvel[:] = rng.normal(0, 0.3, model.nv)
        io.sense(data)
        qh, qdh = _estimate_numpy(model, data)
        assert np.array_equal(io.q, qh) and np.array_equal(io.qd, qdh)
        e_q, e_qd = estimate(model, data)
        assert np.array_equal(e_q, qh) and np.array_equal(e_qd, qdh)
        qm = awgn(qh, snr, ref_rng, groups=2)
        qdm = awgn(qdh, snr, ref_rng, groups=2)
        assert np.array_equal(io.qm, qm) and np.array_equal(io.qdm, qdm)
        tau = rng.normal(0, [20.0] * 3 + [0.5] * 3)
        assert np.array_equal(ctrl_from_tau(qm, tau), _ctrl_numpy(qm, tau))
        c_ref = np.clip(_ctrl_numpy(qm, tau), io.lo, io.hi)
        assert np.array_equal(io.actuate(tau), c_ref)
        assert np.array_equal(io.applied(c_ref), _applied_numpy(qm, c_ref))
        assert np.array_equal(tau_from_ctrl(qm, c_ref), _applied_numpy(qm, c_ref))


@pytest.fixture(scope="module")
def grasp_states():
    """MJCF and (qpos, qvel, ctrl, xfrc_applied) every 10 ms of the first 8 s of the
    default grasp (approach, contact at 2.4 s, wrap, the hold's start)."""
    from octarm_mj.scenarios.config import EpisodeConfig
    from octarm_mj.scenarios.grasp.scenario import run_grasp

    states = []

    def keep(t, model, data, phase):
        states.append((data.qpos.copy(), data.qvel.copy(), data.ctrl.copy(), data.xfrc_applied.copy()))

    cfg = EpisodeConfig(scenario="grasp", grip_test=False, timing=TimingSpec(duration=8.0))
    log, _, xml, _ = run_grasp(cfg, on_frame=keep, frame_dt=0.01)
    assert log.status in ("ok", "stopped")
    return xml, states


@pytest.mark.episode
@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
@pytest.mark.parametrize("condim", [1, 3, 4])
def test_arm_contacts_equal_contact_arrays_and_normal_forces(grasp_states, cone, condim):
    xml, states = grasp_states
    xml = xml.replace("<option ", f'<option cone="{cone}" ', 1)
    xml = xml.replace(
        '<default class="collision">\n        <geom ',
        f'<default class="collision">\n        <geom condim="{condim}" ',
        1,
    )
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.opt.cone == (mujoco.mjtCone.mjCONE_ELLIPTIC if cone == "elliptic" else 0)
    filt = ContactFilter(model)
    assert set(model.geom_condim[filt.arm].tolist()) == {condim}
    data = mujoco.MjData(model)
    pos_buf, f_buf = np.zeros((400, 3)), np.zeros(400)
    seen = 0
    for qpos, qvel, ctrl, xfrc in states:
        data.qpos[:], data.qvel[:], data.ctrl[:], data.xfrc_applied[:] = qpos, qvel, ctrl, xfrc
        mujoco.mj_forward(model, data)
        idx, _, pos, dist = contact_arrays(data, filt)
        f = normal_forces(model, data, idx)
        m, dmin = arm_contacts(model, data, filt, pos_buf, f_buf)
        assert m == len(idx)
        assert np.array_equal(pos_buf[:m], pos) and np.array_equal(f_buf[:m], f)
        assert dmin == (dist.min() if m else np.inf)
        seen += bool(m > 0 and f.max() > 0)
    assert seen >= 10, "the check needs states with force-carrying contacts"


# The Python path, written with numpy as the loop was before its kernels: the
# reference the compiled loop must reproduce exactly.


def _ref_sense(self, data):
    qh, qdh = estimate(self._model, data)
    self.q[:], self.qd[:] = qh, qdh
    self.qm[:] = awgn(qh, self._snr, self._ref_rng, groups=2)
    self.qdm[:] = awgn(qdh, self._snr, self._ref_rng, groups=2)


def _ref_actuate(self, tau):
    self.ctrl[:] = np.clip(ctrl_from_tau(self.qm, tau), self.lo, self.hi)
    return self.ctrl


def _ref_applied(self, ctrl):
    self.tau_applied[:] = tau_from_ctrl(self.qm, ctrl)
    return self.tau_applied


def _ref_arm_contacts(model, data, filt, pos_buf, f_buf):
    idx, _, pos, dist = contact_arrays(data, filt)
    f = normal_forces(model, data, idx)
    pos_buf[: len(idx)], f_buf[: len(idx)] = pos, f
    return len(idx), float(dist.min()) if len(idx) else float("inf")


def _ref_adapt_step(b, q, r, w, eps, gain, frozen, lo, hi, rho):
    s, k = q[:3], q[3:]
    y_sc = b[2] * s * k * k
    y_sa = b[3] * (s - b[4])
    y_kc = b[2] * s * s * k
    num = np.array([w[0] * y_sc * r[:3] + w[1] * y_kc * r[3:], w[0] * y_sa * r[:3]])
    den = eps + w[0] * (y_sc * y_sc + y_sa * y_sa) + w[1] * y_kc * y_kc
    step = gain * num / den
    step[frozen] = 0.0
    rho -= step
    np.clip(rho, lo, hi, out=rho)


def _ref_observer_step(dt, first, k, p, h, tau, p0, integral, h_prev, r_prev, r):
    if first:
        p0[:] = p
    else:
        integral += dt * (tau + h_prev + r_prev)
    r[:] = k * (p - p0 - integral)
    h_prev[:] = h


@pytest.mark.parametrize("seed", range(5))
def test_observer_and_identification_kernels_equal_numpy(seed):
    # The compiled updates of the observer and the stiffness identification (called
    # from inside the controller's compiled step) against numpy versions.
    from octarm_mj.control.adaptation import _adapt_step
    from octarm_mj.control.observer import _observer_step
    from octarm_mj.model.params import ArmParams

    rng = np.random.default_rng(seed)
    b = ArmParams().arrays
    q = np.r_[rng.uniform(0.15, 0.4, 3), rng.uniform(-6, 6, 3)]
    r = rng.standard_normal(6) * [1, 1, 1, 0.01, 0.01, 0.01]
    frozen = rng.uniform(size=(2, 3)) < 0.3
    rho, rho_ref = np.full((2, 3), 1.0), np.full((2, 3), 1.0)
    _adapt_step(b, q, r, np.array([1.0, 400.0]), 1e-6, 0.5, frozen, 0.5, 2.0, rho)
    _ref_adapt_step(b, q, r, np.array([1.0, 400.0]), 1e-6, 0.5, frozen, 0.5, 2.0, rho_ref)
    assert np.array_equal(rho, rho_ref)
    k = rng.uniform(10, 100, 6)
    st = [np.zeros(6) for _ in range(5)]
    st_ref = [np.zeros(6) for _ in range(5)]
    for first in (True, False, False):
        p, h, tau = rng.standard_normal((3, 6))
        rr, rr_ref = np.empty(6), np.empty(6)
        _observer_step(1e-3, first, k, p, h, tau, st[0], st[1], st[2], st[3], rr)
        _ref_observer_step(1e-3, first, k, p, h, tau, st_ref[0], st_ref[1], st_ref[2], st_ref[3], rr_ref)
        st[3][:], st_ref[3][:] = rr, rr_ref
        assert np.array_equal(rr, rr_ref)
        assert all(np.array_equal(a, c) for a, c in zip(st, st_ref, strict=True))


@pytest.mark.parametrize("bound", [None, 0.0, 0.5])
def test_observer_and_identification_updates_equal_numpy(bound):
    # The whole compiled updates (first call, period, trust-region cap, freeze, clip)
    # against numpy versions of them, over a sequence of calls with uneven periods.
    from octarm_mj.control.adaptation import AdaptationGains, StiffnessAdaptation
    from octarm_mj.control.observer import AXIAL_FLOOR, BENDING_FLOOR, MomentumObserver, ObserverGains
    from octarm_mj.model.params import ArmParams

    rng = np.random.default_rng(7)
    _FLOOR = np.array([AXIAL_FLOOR] * 3 + [BENDING_FLOOR] * 3)  # lengths, then curvatures
    k = np.array([20.0, 30.0, 40.0, 10.0, 15.0, 25.0])
    ob = MomentumObserver(ObserverGains(tuple(k), bound))
    ad = StiffnessAdaptation(ArmParams().arrays, AdaptationGains())
    ad.freeze(keep=((0, 2), (1, 0)))
    g = ad.gains
    w = np.array([1.0 / g.force_scale[0] ** 2, 1.0 / g.force_scale[1] ** 2])
    p0 = integral = None
    h_prev, tau_prev, r_prev, n_capped, t_prev = np.zeros(6), np.zeros(6), np.zeros(6), 0, 0.0
    a_st = [np.zeros(6) for _ in range(4)]
    a_first, a_t, a_r, rho_ref = True, 0.0, np.zeros(6), ad.rho.copy()
    t = 0.0
    for _ in range(12):
        t += rng.uniform(1e-4, 2e-3)
        p, h, scale, tau = rng.standard_normal((4, 6))
        q = np.r_[rng.uniform(0.15, 0.4, 3), rng.uniform(-6, 6, 3)]
        d = ob.update(t, p, h, np.abs(scale))
        ob.applied(tau)
        ad.update(t, q, np.r_[p, h, np.abs(scale)])
        ad.applied(tau)
        # numpy: the observer
        if p0 is None:
            p0, integral = p.copy(), np.zeros(6)
        else:
            integral += (t - t_prev) * (tau_prev + h_prev + r_prev)
        r = k * (p - p0 - integral)
        want = (
            r
            if bound is None
            else np.clip(r, -(bound * np.abs(scale) + _FLOOR), bound * np.abs(scale) + _FLOOR)
        )
        n_capped += bool(np.any(want != r))
        h_prev, tau_prev, r_prev, t_prev = h.copy(), tau.copy(), r, t
        assert np.array_equal(d, want) and np.array_equal(ob.residual, r) and ob.n_capped == n_capped
        # numpy: the identification (its own observer, unbounded)
        ka = ad.observer.params[0:6]
        if a_first:
            a_st[0][:] = p
        else:
            a_st[1] += (t - a_t) * ((a_st[3] + a_st[2]) + a_r)
        a_r = ka * ((p - a_st[0]) - a_st[1])
        a_st[2][:], a_st[3][:] = h, tau
        if not a_first:
            _ref_adapt_step(ad._base, q, a_r, w, g.eps, (t - a_t) * g.rate, ad.frozen, g.lo, g.hi, rho_ref)
        a_first, a_t = False, t
        assert np.array_equal(ad.observer.residual, a_r) and np.array_equal(ad.rho, rho_ref)


@pytest.mark.episode
def test_a_grasp_through_the_compiled_loop_equals_the_python_path(monkeypatch):
    # 4 s of the default grasp (approach, contact at 2.4 s, wrap) with noise, the
    # stiffness identification and the contact events: every logged torque, control
    # and state equal to the Python path's, exactly.
    from octarm_mj.plant.mujoco import plant_io
    from octarm_mj.plant.mujoco import stretches as loop
    from octarm_mj.scenarios.config import EpisodeConfig
    from octarm_mj.scenarios.grasp import events
    from octarm_mj.scenarios.grasp.scenario import run_grasp

    cfg = EpisodeConfig(scenario="grasp", grip_test=False, timing=TimingSpec(duration=4.0))
    fast, ev_fast, _, _ = run_grasp(cfg)
    init = PlantIO.__init__

    def ref_init(self, model, *, snr_db, seed):
        init(self, model, snr_db=snr_db, seed=seed)
        self._model, self._snr, self._ref_rng = model, snr_db, np.random.default_rng(seed)

    monkeypatch.setattr(plant_io.PlantIO, "__init__", ref_init)
    monkeypatch.setattr(plant_io.PlantIO, "sense", _ref_sense)
    monkeypatch.setattr(plant_io.PlantIO, "actuate", _ref_actuate)
    monkeypatch.setattr(plant_io.PlantIO, "applied", _ref_applied)
    monkeypatch.setattr(events, "arm_contacts", _ref_arm_contacts)
    # the reference runs the Python loop, step by step (no compiled stretches)
    monkeypatch.setattr(loop.Blocks, "make", staticmethod(lambda *a, **k: None))
    slow, ev_slow, _, _ = run_grasp(cfg)
    assert ev_fast.contact_time is not None and ev_fast.contact_time == ev_slow.contact_time
    for name in ("tau", "ctrl", "qpos", "qvel", "q_meas", "x_mj"):
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.shape == b.shape and np.array_equal(a, b), name
