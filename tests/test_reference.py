"""The checked-in sweep results (renders/reference/) are results of this code.

Each sweep's episode 0 is run again and compared with its row: the same outcome, wrap
and hold. MuJoCo and numba are deterministic on one machine, so the same code and the
same MuJoCo release reproduce a row exactly. The tolerances (0.5 deg, 0.2 mm) allow for
another CPU's floating-point order (the contact-rich grasp amplifies it), not for a
change of behaviour: a different MuJoCo release already changes individual episodes,
which is why ``pyproject.toml`` pins it.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from octarm_mj.sweep import draw_episodes, episode_row

REF = Path(__file__).resolve().parents[1] / "renders" / "reference"

# (file stem, scenario, design, episodes drawn, design seed)
SWEEPS = [
    ("sweep200_heldout_seed7", "grasp", "mismatch", 200, 7),
    ("sweep200_objects_seed5", "grasp", "objects", 200, 5),
]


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
    assert float(row["wrap_angle_deg"]) == pytest.approx(float(ref["wrap_angle_deg"]), abs=0.5)
    hold, hold_ref = row["hold_test_max_displacement_m"], ref["hold_test_max_displacement_m"]
    assert float(hold) == pytest.approx(float(hold_ref), abs=2e-4)
