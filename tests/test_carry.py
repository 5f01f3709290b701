"""The carry scenario: its goal checks on the command line (before simulating) and the
default carry on MuJoCo, which meets every criterion."""

from __future__ import annotations

import pytest

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.config import EpisodeConfig
from octarm_mj.run import main as run_main


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--object", "0.52,-0.12,0.035", "--goal", "0.55,-0.10"], "need 0.1-0.25 m"),  # 3.6 cm away
        (["--object", "0.52,-0.12,0.035", "--goal", "0.52,0.30"], "need 0.1-0.25 m"),  # 42 cm away
        (["--object", "0.40,-0.10,0.035", "--goal", "0.22,-0.05"], "unreachable"),
        (["--object", "0.52,-0.12,0.035", "--goal", "0.5"], "--goal"),
        (["--object", "0.52,-0.12,0.035", "--goal", "a,b"], "--goal"),
    ],
)
def test_carry_refuses_bad_goals_before_simulating(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        run_main(["--scenario", "carry", *argv, "--out", str(tmp_path / "o"), "--no-video", "--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_goal_fields_apply_to_carry_only():
    with pytest.raises(ValueError, match="goal_x"):
        EpisodeConfig(scenario="grasp", object_x=0.5, object_y=0.0, goal_x=0.5, goal_y=0.15)
    with pytest.raises(ValueError, match="object"):
        EpisodeConfig(scenario="carry", goal_x=0.5, goal_y=0.15)
    with pytest.raises(ValueError, match="together"):
        EpisodeConfig(scenario="carry", object_x=0.5, object_y=0.0, goal_x=0.5)


def test_default_carry_places_the_object():
    """The default carry (R 35 mm from (0.52, -0.12) to (0.50, 0.06) m) on MuJoCo meets
    every criterion (placed within 1 cm of the goal, moved <= 5 mm in the release, ...),
    and the model's belief of the object's centre at the release is within 5 mm of
    MuJoCo's (the feedback places the belief, not the object, on the goal)."""
    from octarm_mj.scenarios import run_episode

    m = run_episode(EpisodeConfig(scenario="carry"))
    assert m["ran_to_end"], m["reason"]
    assert m["reason"] == "ok", (m["reason"], m["criteria"])
    assert m["centre_estimate_error_m"] < 0.005
