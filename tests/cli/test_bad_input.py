"""One table of bad inputs to the command lines (``run`` and ``sweep``), their TOML
configuration files and their environment. Each one must end with exit code 2 and one
line on stderr that names the bad value (or the option that holds it), no traceback, and
nothing simulated (no metrics, log or results written).

The commands run in-process (``main(argv)``), which is what ``python -m`` calls.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from _cli import refused

from octarm_mj.cli.run import main as run_main
from octarm_mj.cli.sweep import main as sweep_main
from octarm_mj.util import gl

TIP = ["--scenario", "tip", "--duration", "0.3", "--quiet", "--no-video"]

# (id, argv after the command, strings the error line must contain)
RUN: list[tuple[str, list[str], list[str]]] = [
    ("unknown-scenario", ["--scenario", "swim"], ["swim"]),
    ("unknown-option", ["--bogus"], ["--bogus"]),
    ("duration-text", [*TIP, "--duration", "abc"], ["--duration", "abc"]),
    ("duration-zero", [*TIP, "--duration", "0"], ["duration", "0"]),
    ("duration-negative", [*TIP, "--duration", "-1"], ["duration", "-1"]),
    ("duration-nan", [*TIP, "--duration", "nan"], ["duration", "nan"]),
    ("duration-inf", [*TIP, "--duration", "inf"], ["duration", "inf"]),
    ("duration-huge", [*TIP, "--duration", "1e9"], ["duration"]),
    ("seed-negative", [*TIP, "--seed", "-1"], ["seed", "-1"]),
    ("seed-float", [*TIP, "--seed", "1.5"], ["--seed", "1.5"]),
    ("snr-zero", [*TIP, "--snr", "0"], ["--snr", "0"]),
    ("snr-negative", [*TIP, "--snr", "-5"], ["--snr", "-5"]),
    ("snr-nan", [*TIP, "--snr", "nan"], ["--snr", "nan"]),
    ("segments-zero", [*TIP, "--segments", "0"], ["--segments", "0"]),
    ("segments-huge", [*TIP, "--segments", "200"], ["segments", "200"]),
    ("segments-float", [*TIP, "--segments", "2.5"], ["--segments", "2.5"]),
    ("control-hz-zero", [*TIP, "--control-hz", "0"], ["--control-hz", "0"]),
    ("control-hz-huge", [*TIP, "--control-hz", "1e7"], ["control_hz"]),
    ("control-hz-not-a-divisor", [*TIP, "--control-hz", "300"], ["control_hz", "300"]),
    ("delay-negative", [*TIP, "--delay", "-0.01"], ["delay", "-0.01"]),
    ("delay-huge", [*TIP, "--delay", "1e5"], ["delay"]),
    ("kp-negative", [*TIP, "--kp", "-1"], ["kp", "-1"]),
    ("kv-nan", [*TIP, "--kv", "nan"], ["kv", "nan"]),
    ("kn-inf", [*TIP, "--kn", "inf"], ["kn", "inf"]),
    ("observer-negative", [*TIP, "--observer", "-3"], ["--observer", "-3"]),
    ("observer-unstable", [*TIP, "--observer", "5000"], ["observer_gain", "5000"]),
    ("adapt-both", [*TIP, "--adapt", "--no-adapt"], ["--no-adapt"]),
    ("adapt-paper", ["--scenario", "paper", "--adapt", "--quiet"], ["adaptation"]),
    ("segments-paper", ["--scenario", "paper", "--segments", "5", "--quiet"], ["segments"]),
    ("delay-paper", ["--scenario", "paper", "--delay", "0.01", "--quiet"], ["delay"]),
    ("radius-negative", ["--cylinder-radius", "-0.01", "--no-video"], ["--cylinder-radius", "-0.01"]),
    ("radius-huge", ["--cylinder-radius", "0.3", "--no-video"], ["cylinder_radius", "0.3"]),
    ("mass-zero", ["--cylinder-mass", "0", "--no-video"], ["--cylinder-mass", "0"]),
    ("mass-out-of-range", ["--object", "0.5,0.1,0.04", "--cylinder-mass", "5", "--no-video"], ["mass", "5"]),
    ("friction-inf", ["--cylinder-friction", "inf", "--no-video"], ["--cylinder-friction", "inf"]),
    ("object-two-numbers", ["--object", "0.5,0.1", "--no-video"], ["--object", "0.5,0.1"]),
    ("object-text", ["--object", "a,b,c", "--no-video"], ["--object", "a,b,c"]),
    ("object-off-the-table", ["--object", "2.0,0.0,0.04", "--no-video"], ["(2, 0)", "off the table"]),
    ("object-radius-small", ["--object", "0.5,0.1,0.01", "--no-video"], ["0.01"]),
    ("object-radius-large", ["--object", "0.5,0.1,0.09", "--no-video"], ["0.09"]),
    ("object-on-the-arm", ["--object", "0.2,0.0,0.04", "--no-video"], ["arm"]),
    ("object-negative-x", ["--object", "-0.45,0,0.035", "--no-video"], ["off the table"]),
    ("object-and-radius", ["--object", "0.5,0.1,0.04", "--cylinder-radius", "0.03"], ["--cylinder-radius"]),
    ("friction-huge", ["--cylinder-friction", "1e9", "--no-video"], ["friction", "1e+09"]),
    ("mass-tiny", ["--cylinder-mass", "1e-9", "--no-video"], ["mass", "1e-09"]),
    ("mass-huge", ["--cylinder-mass", "1e6", "--no-video"], ["mass", "1e+06"]),
    ("goal-without-carry", ["--goal", "0.5,0.1", "--no-video"], ["goal_x", "grasp"]),
    (
        "goal-too-close",
        ["--scenario", "carry", "--object", "0.5,-0.1,0.04", "--goal", "0.52,-0.1", "--no-video"],
        ["goal"],
    ),
    (
        "goal-off-the-table",
        ["--scenario", "carry", "--object", "0.5,-0.1,0.04", "--goal", "0.5,0.9", "--no-video"],
        ["goal"],
    ),
    ("config-missing", ["--config", "/nonexistent/c.toml"], ["c.toml"]),
    ("out-empty", [*TIP, "--out", ""], ["--out"]),
    ("out-in-proc", [*TIP, "--out", "/proc/octarm"], ["/proc/octarm"]),
]

# (id, TOML text, strings the error line must contain); run as --config FILE
TOML: list[tuple[str, str, list[str]]] = [
    ("toml-syntax", "segments = [\n", ["not valid TOML"]),
    ("toml-unknown-key", "segmnets = 3\n", ["segmnets"]),
    ("toml-unknown-table", "[plantt]\nmass = [1.0, 1.0, 1.0]\n", ["plantt"]),
    ("toml-scenario", 'scenario = "swim"\n', ["swim"]),
    ("toml-duration-string", 'scenario = "tip"\nduration = "long"\n', ["duration"]),
    ("toml-duration-huge", 'scenario = "tip"\nduration = 1e9\n', ["duration"]),
    ("toml-duration-nan", 'scenario = "tip"\nduration = nan\n', ["duration", "nan"]),
    ("toml-seed-float", 'scenario = "tip"\nseed = 1.5\n', ["seed", "1.5"]),
    ("toml-segments-huge", 'scenario = "tip"\nsegments = 200\n', ["segments", "200"]),
    ("toml-control-hz-huge", 'scenario = "tip"\ncontrol_hz = 1e7\n', ["control_hz"]),
    ("toml-delay-huge", 'scenario = "tip"\nactuator_delay_s = 1e5\n', ["actuator_delay_s"]),
    ("toml-limit-timeconst", "joint_limit_timeconst = 0.0005\n", ["joint_limit_timeconst", "0.0005"]),
    ("toml-switch-inf", 'scenario = "grasp"\nswitch_at = inf\n', ["switch_at", "inf"]),
    ("toml-kp-negative", 'scenario = "tip"\nkp = -1.0\n', ["kp", "-1"]),
    ("toml-adaptation-string", 'scenario = "tip"\nadaptation = "yes"\n', ["adaptation", "yes"]),
    ("toml-mass-scale-negative", "model_mass_scale = [1.0, -1.0, 1.0]\n", ["model_mass_scale"]),
    ("toml-axial-scale-short", "model_axial_scale = [1.0, 1.0]\n", ["model_axial_scale"]),
    ("toml-plant-mass-negative", "[plant]\nmass = [1.0, -1.0, 1.0]\n", ["mass"]),
    ("toml-plant-length-zero", "[plant]\nrest_length = [0.3, 0.0, 0.3]\n", ["rest_length"]),
    ("toml-plant-stiffness-inf", "[plant]\nbending_stiffness = [inf, 1.0, 1.0]\n", ["bending_stiffness"]),
    ("toml-plant-gravity-text", '[plant]\ngravity = "down"\n', ["gravity"]),
    ("toml-plant-unknown", "[plant]\nmasss = [1.0, 1.0, 1.0]\n", ["masss"]),
    (
        "toml-plant-undamped",
        'scenario = "tip"\n[plant]\naxial_damping = [0.1, 0.1, 0.1]\n',
        ["axial_damping", "0.1"],
    ),
    ("toml-cylinder-dx", 'scenario = "grasp"\ncylinder_dx = 0.5\n', ["cylinder_dx"]),
    ("toml-plant-mass-scalar", "[plant]\nmass = 1.0\n", ["plant.arm", "list of numbers"]),
    ("toml-binary", "\x00\xff\x89PNG garbage \x01", ["c.toml", "not valid TOML"]),
]

# (id, argv of the sweep, strings the error line must contain); --out is added
SWEEP: list[tuple[str, list[str], list[str]]] = [
    ("sweep-samples-zero", ["--samples", "0"], ["--samples", "0"]),
    ("sweep-samples-huge", ["--samples", "1000000000"], ["--samples", "1000000000"]),
    ("sweep-samples-text", ["--samples", "many"], ["--samples", "many"]),
    ("sweep-seed-negative", ["--seed", "-2"], ["--seed", "-2"]),
    ("sweep-segments-zero", ["--segments", "0"], ["--segments", "0"]),
    ("sweep-duration-negative", ["--duration", "-1"], ["--duration", "-1"]),
    ("sweep-workers-zero", ["--workers", "0"], ["--workers", "0"]),
    ("sweep-design", ["--design", "random"], ["random"]),
    ("sweep-carry-design-with-grasp", ["--design", "carry"], ["--design carry", "grasp"]),
    ("sweep-carry-without-its-design", ["--scenario", "carry"], ["--scenario carry", "mismatch"]),
    ("sweep-scenario", ["--scenario", "swim"], ["swim"]),
    ("sweep-resume-and-overwrite", ["--resume", "--overwrite"], ["--overwrite"]),
    ("sweep-scheduler-malformed", ["--scheduler", "not an address", "--samples", "2"], ["not an address"]),
]

# (id, attributes of octarm_mj.util.gl to set, argv, strings the error line must contain)
ENV: list[tuple[str, dict[str, str], list[str], list[str]]] = [
    ("env-mujoco-gl", {"INVALID_MUJOCO_GL": "vulkan9"}, ["--scenario", "grasp"], ["MUJOCO_GL", "vulkan9"]),
]


def _outputs(folder: Path) -> list[str]:
    if not folder.exists():
        return []
    return sorted(p.name for p in folder.iterdir() if p.name != "config.toml")


def test_the_table_has_at_least_60_rows():
    assert len(RUN) + len(TOML) + len(SWEEP) + len(ENV) >= 60


@pytest.mark.parametrize(("argv", "needles"), [r[1:] for r in RUN], ids=[r[0] for r in RUN])
def test_run_refuses(argv, needles, tmp_path, capsys):
    out = tmp_path / "out"
    if "--out" not in argv:
        argv = [*argv, "--out", str(out)]
    err = refused(run_main, argv, capsys)
    assert all(n in err for n in needles), (needles, err)
    assert _outputs(out) == []


@pytest.mark.parametrize(("text", "needles"), [r[1:] for r in TOML], ids=[r[0] for r in TOML])
def test_run_refuses_a_config_file(text, needles, tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    err = refused(run_main, ["--config", str(cfg), "--out", str(out), "--quiet", "--no-video"], capsys)
    assert all(n in err for n in needles), (needles, err)
    assert _outputs(out) == []


@pytest.mark.episode
@pytest.mark.parametrize(("argv", "needles"), [r[1:] for r in SWEEP], ids=[r[0] for r in SWEEP])
def test_sweep_refuses(argv, needles, tmp_path, capsys):
    out = tmp_path / "sweep"
    err = refused(sweep_main, [*argv, "--out", str(out)], capsys)
    assert all(n in err for n in needles), (needles, err)
    assert not (out / "results.csv").exists()


@pytest.mark.parametrize(("attrs", "argv", "needles"), [r[1:] for r in ENV], ids=[r[0] for r in ENV])
def test_run_refuses_a_bad_environment(attrs, argv, needles, tmp_path, capsys, monkeypatch):
    # octarm_mj reads MUJOCO_GL once, at import; the flag it sets is what the run consults.
    for k, v in attrs.items():
        monkeypatch.setattr(gl, k, v)
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    out = tmp_path / "out"
    err = refused(run_main, [*argv, "--out", str(out)], capsys)
    assert all(n in err for n in needles), (needles, err)
    assert _outputs(out) == []
