"""Tests of octarm_mj.model.params.ArmParams: validation, derived arrays, scaled(), immutability."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from octarm_mj.model.params import NSEC, ArmParams

TRIPLE_FIELDS = [f.name for f in dataclasses.fields(ArmParams) if f.name != "gravity"]
POSITIVE_FIELDS = [
    "rest_length",
    "mass",
    "radius",
    "bending_stiffness",
    "axial_stiffness",
    "min_length",
    "max_length",
    "max_curvature",
]
NONNEG_FIELDS = ["bending_damping", "axial_damping"]


def _with(name: str, index: int, value: float) -> tuple:
    """Default value of field `name` with entry `index` replaced by `value`."""
    vals = list(getattr(ArmParams(), name))
    vals[index] = value
    return tuple(vals)


def test_defaults_valid():
    p = ArmParams()
    for name in TRIPLE_FIELDS:
        val = getattr(p, name)
        assert isinstance(val, tuple) and len(val) == NSEC, name
        assert all(isinstance(x, float) and math.isfinite(x) for x in val), name
    assert p.gravity == (0.0, 0.0)
    lo, hi = p.q_lower(), p.q_upper()
    assert lo.shape == hi.shape == (6,)
    assert np.all(lo < hi)
    # the rest configuration is inside the limits and straight
    assert np.all(lo <= p.q_rest) and np.all(p.q_rest <= hi)
    np.testing.assert_array_equal(p.q_rest[3:], 0.0)
    np.testing.assert_array_equal(lo[3:], -hi[3:])
    for i in range(NSEC):
        assert p.min_length[i] < p.rest_length[i] < p.max_length[i]
        assert p.radius[i] < p.rest_length[i]


def test_derived_arrays():
    p = ArmParams()
    a = p.arrays
    assert a.shape == (8, NSEC)
    # derived rows are simple products/quotients of the fields: tolerance = a few ulps
    np.testing.assert_allclose(a[0], p.mass, rtol=1e-15)
    np.testing.assert_allclose(a[1], np.asarray(p.radius) ** 2 / 4, rtol=1e-15)
    np.testing.assert_allclose(a[2], np.asarray(p.bending_stiffness) / np.asarray(p.rest_length), rtol=1e-15)
    np.testing.assert_allclose(a[3], p.axial_stiffness, rtol=1e-15)
    np.testing.assert_allclose(a[4], p.rest_length, rtol=1e-15)
    np.testing.assert_allclose(a[5], p.bending_damping, rtol=1e-15)
    np.testing.assert_allclose(a[6], p.axial_damping, rtol=1e-15)
    # the cached arrays must not be writable (they are shared by every caller)
    with pytest.raises(ValueError):
        a[0, 0] = 1.0
    with pytest.raises(ValueError):
        p.gravity_array[0] = 1.0


def test_accepts_numpy_and_lists():
    p = ArmParams(mass=np.array([1.0, 0.5, 0.25]), gravity=[0.0, -9.81])
    assert p.mass == (1.0, 0.5, 0.25)
    assert isinstance(p.mass, tuple)
    assert p.gravity == (0.0, -9.81)


@pytest.mark.parametrize("name", NONNEG_FIELDS)
def test_zero_damping_allowed(name):
    p = ArmParams(**{name: (0.0, 0.0, 0.0)})
    assert getattr(p, name) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("bad", [0.0, -0.1])
@pytest.mark.parametrize("name", POSITIVE_FIELDS)
def test_non_positive_rejected(name, bad):
    with pytest.raises(ValueError, match=rf"ArmParams\.{name}\b.*> 0"):
        ArmParams(**{name: _with(name, 1, bad)})


@pytest.mark.parametrize("name", NONNEG_FIELDS)
def test_negative_damping_rejected(name):
    with pytest.raises(ValueError, match=rf"ArmParams\.{name}\b.*>= 0"):
        ArmParams(**{name: _with(name, 2, -1e-3)})


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", TRIPLE_FIELDS)
def test_non_finite_rejected(name, bad):
    with pytest.raises(ValueError, match=rf"ArmParams\.{name}\b.*finite"):
        ArmParams(**{name: _with(name, 0, bad)})


@pytest.mark.parametrize(
    "value",
    [(1.0, 2.0), (1.0, 2.0, 3.0, 4.0), 1.0, ((1.0, 2.0, 3.0), (1.0, 2.0, 3.0)), ()],
    ids=["len2", "len4", "scalar", "2d", "empty"],
)
@pytest.mark.parametrize("name", TRIPLE_FIELDS)
def test_wrong_shape_rejected(name, value):
    with pytest.raises(ValueError, match=rf"ArmParams\.{name}\b.*shape \(3,\)"):
        ArmParams(**{name: value})


@pytest.mark.parametrize("name", ["mass", "rest_length", "axial_damping"])
def test_non_numeric_rejected(name):
    with pytest.raises(ValueError, match=rf"ArmParams\.{name}\b"):
        ArmParams(**{name: ("a", "b", "c")})


@pytest.mark.parametrize(
    "kw",
    [
        {"rest_length": (0.20, 0.28, 0.26)},  # rest < min in section 0
        {"rest_length": (0.30, 0.21, 0.26)},  # rest == min in section 1
        {"rest_length": (0.30, 0.28, 0.36)},  # rest == max in section 2
        {"min_length": (0.31, 0.21, 0.20)},  # min > rest in section 0
        {"max_length": (0.40, 0.27, 0.36)},  # max < rest in section 1
    ],
)
def test_length_ordering_rejected(kw):
    with pytest.raises(ValueError, match=r"min_length < rest_length < max_length"):
        ArmParams(**kw)


def test_radius_must_be_below_rest_length():
    with pytest.raises(ValueError, match=r"ArmParams\.radius\[1\]"):
        ArmParams(radius=(0.045, 0.28, 0.025))


@pytest.mark.parametrize(
    "g",
    [
        (0.0, 0.0, -9.81),
        (-9.81,),
        -9.81,
        (math.nan, 0.0),
        (0.0, math.inf),
        ("a", "b"),
        None,
        ((0.0, 1.0), (2.0, 3.0)),
    ],
    ids=["len3", "len1", "scalar", "nan", "inf", "str", "none", "2d"],
)
def test_bad_gravity_rejected(g):
    with pytest.raises(ValueError, match=r"ArmParams\.gravity"):
        ArmParams(gravity=g)


def test_gravity_converted_to_floats():
    p = ArmParams(gravity=np.array([1, -9]))
    assert p.gravity == (1.0, -9.0)
    assert all(isinstance(x, float) for x in p.gravity)


@pytest.mark.parametrize("fac", [0.5, 1.0, 1.2, 2])
def test_scaled(fac):
    p = ArmParams()
    p2 = p.scaled(mass=fac, axial_stiffness=fac)
    assert p2 is not p
    # a single multiplication per entry: exact up to one rounding
    np.testing.assert_allclose(p2.mass, np.asarray(p.mass) * fac, rtol=1e-15)
    np.testing.assert_allclose(p2.axial_stiffness, np.asarray(p.axial_stiffness) * fac, rtol=1e-15)
    for f in dataclasses.fields(ArmParams):
        if f.name not in ("mass", "axial_stiffness"):
            assert getattr(p2, f.name) == getattr(p, f.name), f.name
    # the original is untouched
    assert p == ArmParams()
    # derived arrays follow the scaled values
    np.testing.assert_allclose(p2.arrays[0], p2.mass, rtol=1e-15)


def test_scaled_no_factors_is_equal_copy():
    p = ArmParams(gravity=(0.0, -9.81))
    assert p.scaled() == p


@pytest.mark.parametrize("fac", [0.0, -1.0, math.nan, math.inf, -math.inf])
def test_scaled_rejects_bad_factor(fac):
    with pytest.raises(ValueError, match=r"scale factor for mass"):
        ArmParams().scaled(mass=fac)


def test_scaled_result_is_validated():
    # scaling the rest lengths far up breaks min < rest < max: must not pass silently
    with pytest.raises(ValueError, match=r"min_length < rest_length < max_length"):
        ArmParams().scaled(rest_length=2.0)


def test_frozen():
    p = ArmParams()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.mass = (1.0, 1.0, 1.0)  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.gravity = (0.0, -9.81)  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        del p.radius  # type: ignore[misc]
    assert p == ArmParams()
    assert hash(p) == hash(ArmParams())


def test_readme_defaults():
    """README (Model and parameters): every default of ArmParams as the README states it:
    a trunk of 0.84 m tapering from 45 to 25 mm radius, masses 0.90 / 0.60 / 0.35 kg,
    EI = 0.60 / 0.30 / 0.12 N m^2, axial stiffness 600 / 450 / 300 N/m, bending damping
    0.20 / 0.10 / 0.04 N m s, axial damping 20 / 14 / 8 N s/m, lengths within [0.22, 0.40],
    [0.21, 0.38], [0.20, 0.36] m, |k| up to 8 / 12 / 20 1/m; no gravity in the plane."""
    p = ArmParams()
    assert sum(p.rest_length) == pytest.approx(0.84, abs=1e-12)
    assert p.radius[0] == 0.045 and p.radius[-1] == 0.025
    assert list(p.radius) == sorted(p.radius, reverse=True)  # tapers to the tip
    assert p.mass == (0.90, 0.60, 0.35)
    assert p.bending_stiffness == (0.60, 0.30, 0.12)
    assert p.axial_stiffness == (600.0, 450.0, 300.0)
    assert p.bending_damping == (0.20, 0.10, 0.04)
    assert p.axial_damping == (20.0, 14.0, 8.0)
    assert list(zip(p.min_length, p.max_length, strict=True)) == [(0.22, 0.40), (0.21, 0.38), (0.20, 0.36)]
    assert p.max_curvature == (8.0, 12.0, 20.0)
    assert p.gravity == (0.0, 0.0)
