"""The checked-in test-seed sweeps (renders/reference/, those in SWEEPS) are results of
this code; the older tables there are of earlier code (docs/test_seeds.md gives each
one's commit).

Each sweep's episode 0 is run again and compared with its row: the same outcome, wrap
and hold (a carry: placement). MuJoCo and numba are deterministic on one machine, so the same code and the
same MuJoCo release reproduce a row exactly. The tolerances (2 deg, 1 mm) allow for
another CPU's floating-point order, which the contact-rich grasp amplifies (MuJoCo 4.0.1
against 4.1.0 moved the seed-2 held-out holds by 0.11 mm in the median, 2 mm at most),
not for a change of behaviour. A different MuJoCo release changes individual episodes
(4 of those 200 changed outcome), which is why ``pyproject.toml`` pins it.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from octarm_mj.sweep import draw_episodes, episode_row

REF = Path(__file__).resolve().parents[2] / "renders" / "reference"

# (file stem, scenario, design, episodes drawn, design seed)
SWEEPS = [
    ("sweep200_mismatch_seed487684", "grasp", "mismatch", 200, 487684),
    ("sweep200_objects_seed399642", "grasp", "objects", 200, 399642),
    ("sweep100_carry_seed620050", "carry", "carry", 100, 620050),
]


@pytest.mark.episode
@pytest.mark.parametrize(("stem", "scenario", "design", "n", "seed"), SWEEPS, ids=[s[0] for s in SWEEPS])
def test_reference_episode_reproduces(stem, scenario, design, n, seed):
    rows = list(csv.DictReader(open(REF / f"{stem}_results.csv")))
    assert len(rows) == n
    ref = next(r for r in rows if r["episode"] == "0")
    ep = draw_episodes(n, scenario=scenario, seed=seed, design=design)[0]
    for k, v in ep["knobs"].items():  # the same draw
        assert float(ref[k]) == pytest.approx(v, rel=1e-12), k
    row = episode_row(ep)
    assert row["reason"] == ref["reason"]
    assert float(row["wrap_angle_deg"]) == pytest.approx(float(ref["wrap_angle_deg"]), abs=2.0)
    key = "placement_error_m" if scenario == "carry" else "hold_test_max_displacement_m"
    assert float(row[key]) == pytest.approx(float(ref[key]), abs=1e-3)
