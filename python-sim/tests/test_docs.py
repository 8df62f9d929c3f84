"""The README shows the real experiment file, not a reduced copy that can drift."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_the_readme_shows_the_shipped_table1_experiment():
    readme = (REPO / "README.md").read_text()
    start = readme.index("```toml\n", readme.index("**Experiment files**")) + len("```toml\n")
    block = readme[start : readme.index("```\n", start)]
    assert block == (REPO / "experiments" / "table1.toml").read_text()
