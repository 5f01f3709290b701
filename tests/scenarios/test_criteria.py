"""The shared success logic on constructed values: the labels' order, the grip, the
limits and a lost object."""

from __future__ import annotations

import math

import numpy as np
import pytest

from octarm_mj.scenarios.criteria import (
    GRIP_MIN_WEIGHTS,
    LIMIT_MAX_RATIO,
    OBJECT_LOST_M,
    Criterion,
    grip_criterion,
    judge,
    limits_criterion,
    lost_criterion,
    object_excursion,
)


def _judged(*, ended=True, end_reason="no contact", loop_failed=False, lost=0.0, criteria=()):
    m: dict = {}
    judge(
        m,
        ended=ended,
        end_reason=end_reason,
        loop_failed=loop_failed,
        required={},
        first=[lost_criterion(lost)],
        criteria=list(criteria),
    )
    return m


def test_a_failure_is_labelled_by_what_happened_first():
    short = Criterion("wrap_angle_deg", 120.0, 180.0, at_most=False, reason="wrap below 180 deg")
    weak = grip_criterion(0.1, 0.98, measured=True)
    # the loop's own end comes first, even with the object flung
    assert _judged(ended=False, end_reason="diverged", loop_failed=True, lost=2.0)["reason"] == "diverged"
    # a flung object is lost, not "no contact" nor a short wrap
    assert _judged(ended=False, lost=2.0)["reason"] == "object lost"
    assert _judged(lost=0.3, criteria=[short, weak])["reason"] == "object lost"
    assert _judged(ended=False, lost=0.01)["reason"] == "no contact"
    # then the criteria in their order
    assert _judged(criteria=[short, weak])["reason"] == "wrap below 180 deg"
    assert _judged(criteria=[weak])["reason"] == "weak grip"
    # an unknown excursion (no finite row) does not claim the object was lost
    m = _judged(ended=False, lost=math.nan)
    assert m["reason"] == "no contact" and m["criteria"]["object_excursion_m"]["value"] is None


def test_the_grip_must_hold_the_objects_weight_beyond_friction_and_be_measured():
    w = 0.2 * 9.81
    assert GRIP_MIN_WEIGHTS == 1.0
    assert grip_criterion(w, w, measured=True).passed  # the limit itself passes
    c = grip_criterion(0.99 * w, w, measured=True)
    assert not c.passed and c.reason == "weak grip"
    c = grip_criterion(5.0, w, measured=False)
    assert not c.passed and c.reason == "grip not measured" and c.as_dict()["value"] is None
    assert _judged(criteria=[c])["success"] is False


def test_the_limits_criterion_reads_the_largest_ratio():
    assert LIMIT_MAX_RATIO == 1.02
    assert limits_criterion({"limit_max_ratio": 1.02}).passed
    c = limits_criterion({"limit_max_ratio": 1.0201})
    assert not c.passed and c.reason == "over limits"
    assert not limits_criterion({"limit_max_ratio": None}).passed  # not measured: no success
    assert not limits_criterion({"limit_max_ratio": math.inf}).passed


def test_object_excursion_from_a_point_and_from_a_carry_segment():
    # qpos columns 3, 4 are the object's x, y; a NaN row (after a blow-up) is no reading
    qpos = np.zeros((5, 7))
    qpos[:, 3:5] = [[0.5, 0.0], [0.52, 0.0], [0.5, 0.03], [0.6, 0.1], [np.nan, np.nan]]
    assert object_excursion(qpos, 3, (0.5, 0.0)) == pytest.approx(math.hypot(0.1, 0.1), rel=1e-12)
    # along the way from (0.5, 0) to (0.6, 0.1) nothing strays: 0.03 off at (0.5, 0.03)
    d = object_excursion(qpos, 3, (0.5, 0.0), (0.6, 0.1))
    assert d == pytest.approx(0.03 / math.sqrt(2.0), rel=1e-12)
    # beyond the goal's end of the segment the distance is to the goal itself
    qpos[3, 3:5] = [0.7, 0.1]
    assert object_excursion(qpos, 3, (0.5, 0.0), (0.6, 0.1)) == pytest.approx(0.1, rel=1e-12)
    assert math.isnan(object_excursion(np.full((2, 7), np.nan), 3, (0.5, 0.0)))
    assert lost_criterion(OBJECT_LOST_M).passed and not lost_criterion(OBJECT_LOST_M + 1e-9).passed
