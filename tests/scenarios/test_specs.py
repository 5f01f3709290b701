"""The configuration's parts (octarm_mj.scenarios.specs) and their layout in EpisodeConfig
and its TOML files (octarm_mj.scenarios.config)."""

from __future__ import annotations

import math
import re

import pytest

from octarm_mj.model.params import ArmParams
from octarm_mj.scenarios.config import FLAT_NAMES, PARTS, EpisodeConfig, load_config, save_config
from octarm_mj.scenarios.specs import (
    ControllerSpec,
    GoalSpec,
    ModelErrors,
    NoiseSpec,
    ObjectSpec,
    PlantSpec,
    TimingSpec,
)

# (spec, field, a bad value): each refused by the spec alone, naming "part.field"
BAD = [
    (TimingSpec, "duration", -1.0),
    (TimingSpec, "switch_at", math.inf),
    (TimingSpec, "control_hz", 300.0),
    (TimingSpec, "actuator_delay_s", 2.0),
    (PlantSpec, "segments", 0),
    (PlantSpec, "joint_limit_timeconst", 5.0),
    (PlantSpec, "arm", {"mass": (1, 1, 1)}),
    (ModelErrors, "mass", (1.0, -1.0, 1.0)),
    (ModelErrors, "axial", (1.0, 1.0)),
    (ControllerSpec, "kp", 0.0),
    (ControllerSpec, "kn", -1.0),
    (ControllerSpec, "observer_gain", math.nan),
    (ControllerSpec, "adaptation", "yes"),
    (NoiseSpec, "snr_db", 0.0),
    (ObjectSpec, "radius", 0.5),
    (ObjectSpec, "mass", 0.0),
    (ObjectSpec, "dx", 0.3),
    (ObjectSpec, "x", "0.5"),
    (GoalSpec, "y", math.nan),
]
PART_OF = {cls: name for name, cls in PARTS.items()}


@pytest.mark.parametrize(("spec", "name", "value"), BAD, ids=[f"{s.__name__}.{n}" for s, n, _ in BAD])
def test_each_part_refuses_a_bad_value_by_its_place(spec, name, value):
    with pytest.raises(ValueError, match=re.escape(f"{PART_OF[spec]}.{name}")):
        spec(**{name: value})


def test_pairs_are_given_together():
    with pytest.raises(ValueError, match="together"):
        ObjectSpec(x=0.5)
    with pytest.raises(ValueError, match="together"):
        GoalSpec(y=0.1)
    assert ObjectSpec(x=0.5, y=0.1).placed and not ObjectSpec().placed
    assert GoalSpec(0.5, 0.2).given and not GoalSpec().given


def test_numbers_become_floats_and_factors_triples():
    t = TimingSpec(duration=5, control_hz=500)
    assert type(t.duration) is float and type(t.control_hz) is float
    assert ModelErrors(mass=1.2).mass == (1.2, 1.2, 1.2)
    arm = ModelErrors(bending=(1.0, 2.0, 1.0)).apply(ArmParams())
    assert arm.bending_stiffness == (0.60, 0.60, 0.12)  # x2 on section 2 only (exact in binary)


def test_an_object_off_the_table_is_refused_by_the_object_itself():
    with pytest.raises(ValueError, match="off the table"):
        ObjectSpec(x=5.0, y=0.0)


def test_updated_takes_paths_flat_names_and_parts():
    cfg = EpisodeConfig()
    a = cfg.updated(**{"timing.duration": 5.0, "object.radius": 0.04})
    b = cfg.updated(duration=5.0, cylinder_radius=0.04)
    c = cfg.updated(timing=TimingSpec(duration=5.0), object=ObjectSpec(radius=0.04))
    assert a == b == c
    assert a.timing.duration == 5.0 and a.object.radius == 0.04 and a.get("cylinder_radius") == 0.04
    assert cfg.timing.duration is None  # a copy: the original is unchanged
    assert cfg.with_overrides(duration=None, seed=4) == cfg.updated(seed=4)
    for bad in ("timing.nope", "nope", "nope.x"):
        with pytest.raises(ValueError, match=re.escape(repr(bad))):
            cfg.updated(**{bad: 1.0})


def test_a_refusal_says_which_flat_name_it_was_given_by():
    with pytest.raises(ValueError, match=r"object\.radius.*given as cylinder_radius"):
        EpisodeConfig().updated(cylinder_radius=0.3)


def test_every_flat_name_names_a_field_and_every_field_has_one():
    cfg = EpisodeConfig()
    paths = {f"{p}.{n}" for p, cls in PARTS.items() for n in cls.__dataclass_fields__}
    assert set(FLAT_NAMES.values()) == paths - {"plant.arm"}
    for flat, path in FLAT_NAMES.items():
        assert cfg.get(flat) == cfg.get(path)


def _write(path, text):
    path.write_text(text)
    return str(path)


def test_the_flat_layout_loads_as_the_nested_one(tmp_path):
    flat = _write(
        tmp_path / "flat.toml",
        'scenario = "grasp"\nduration = 5.0\nmodel_mass_scale = [1.1, 1.0, 0.9]\nsnr_db = "none"\n'
        "cylinder_radius = 0.04\nobject_x = 0.5\nobject_y = 0.1\nsegments = 12\n"
        "[plant]\nmass = [1.0, 0.6, 0.3]\n",
    )
    nested = _write(
        tmp_path / "nested.toml",
        'scenario = "grasp"\n[timing]\nduration = 5.0\n[model]\nmass = [1.1, 1.0, 0.9]\n'
        '[noise]\nsnr_db = "none"\n[object]\nradius = 0.04\nx = 0.5\ny = 0.1\n'
        "[plant]\nsegments = 12\n[plant.arm]\nmass = [1.0, 0.6, 0.3]\n",
    )
    a, b = load_config(flat), load_config(nested)
    assert a == b
    assert a.plant.arm.mass == (1.0, 0.6, 0.3) and a.plant.segments == 12 and a.noise.snr_db is None


def test_save_writes_a_table_per_part_and_loads_back(tmp_path):
    cfg = EpisodeConfig(
        scenario="carry",
        seed=7,
        timing=TimingSpec(duration=9.0, control_hz=500.0),
        plant=PlantSpec(ArmParams(mass=(1.0, 0.5, 0.3)), 8, 0.01),
        model=ModelErrors(mass=1.1),
        controller=ControllerSpec(kp=300.0, adaptation=False),
        noise=NoiseSpec(None),
        object=ObjectSpec(x=0.5, y=0.0, radius=0.04),
        goal=GoalSpec(0.5, 0.15),
        grip_test=False,
    )
    path = str(tmp_path / "c.toml")
    save_config(cfg, path)
    text = open(path).read()
    for part in (*PARTS, "plant.arm"):
        assert f"\n[{part}]\n" in text
    assert load_config(path) == cfg


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[timing]\nspeed = 1.0\n", "timing has no field 'speed'"),
        ("[object]\nradius = 0.5\n", "object.radius"),
        ("model_mass_scale = [1.0, -1.0, 1.0]\n", "given as model_mass_scale"),
        ("timing = 3\n", "timing must be a table"),
        ("[plant.arm]\nheft = [1, 1, 1]\n", "heft"),
        ("[plant]\narm = 3\n", "plant.arm must be a table"),
    ],
)
def test_a_bad_file_is_one_line_naming_the_file_and_the_field(tmp_path, text, needle):
    path = _write(tmp_path / "bad.toml", text)
    with pytest.raises(ValueError) as info:
        load_config(path)
    msg = str(info.value)
    assert needle in msg and "bad.toml" in msg and "\n" not in msg, msg


def test_fields_the_scenario_lacks_are_refused_by_the_configuration():
    with pytest.raises(ValueError, match=r"plant\.segments does not apply to scenario 'paper'"):
        EpisodeConfig(scenario="paper", plant=PlantSpec(segments=5))
    with pytest.raises(ValueError, match=r"object\.x, object\.y do not apply"):
        EpisodeConfig(scenario="tip", object=ObjectSpec(x=0.5, y=0.1))
    with pytest.raises(ValueError, match="observer_gain"):
        EpisodeConfig(timing=TimingSpec(control_hz=100.0), controller=ControllerSpec(observer_gain=250.0))


@pytest.mark.parametrize("doc", ["README.md", "docs/robustness.md"])
def test_the_documented_toml_examples_load(tmp_path, doc):
    import pathlib

    text = (pathlib.Path(__file__).parents[2] / doc).read_text()
    blocks = re.findall(r"```toml\n(.*?)```", text, re.S)
    assert blocks, doc
    for i, block in enumerate(blocks):
        cfg = load_config(_write(tmp_path / f"{i}.toml", block))
        assert cfg != EpisodeConfig(scenario=cfg.scenario)  # each example sets something
