"""docs/test_seeds.md, the record of every test-seed run: each test seed is fresh (1000 or
above), run once per design, with its commit and command; the README quotes only rates
listed there."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = {"mismatch", "objects", "objects+mismatch", "carry", "shapes"}


def _table(text: str, heading: str) -> list[list[str]]:
    part = text.split(heading, 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in part.splitlines() if ln.startswith("|")][2:]  # past the header
    return [[c.strip() for c in ln.strip("|").split("|")] for ln in rows]


def test_every_test_seed_run_is_listed_once_with_its_commit_and_command():
    rows = _table((ROOT / "docs" / "test_seeds.md").read_text(), "## Every test-seed run")
    seen = set()
    for design, seed, commit, command, result, criteria in rows:
        assert design in DESIGNS, design
        assert int(seed) >= 1000, seed  # development seeds are 0-999
        assert re.fullmatch(r"`?[0-9a-f]{7,40}`?", commit), commit
        assert f"--seed {seed}" in command and "octarm_mj.sweep" in command, command
        assert re.search(r"\d+/\d+", result), result
        assert criteria, design
        assert (design, seed) not in seen, (design, seed)  # run once
        seen.add((design, seed))


def test_the_readme_quotes_only_listed_test_seed_rates():
    rows = _table((ROOT / "docs" / "test_seeds.md").read_text(), "## Every test-seed run")
    listed = {(r[0], r[1]): r[4] for r in rows}
    readme = (ROOT / "README.md").read_text()
    for design, seed in re.findall(r"test seed \(([a-z+]+) (\d+)\)", readme):
        assert (design, seed) in listed, (design, seed)
