"""What a user reads matches the code: the README shows the real experiment file, not a
reduced copy that can drift, and every Python tool answers `--version`."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_the_readme_shows_the_shipped_table1_experiment():
    readme = (REPO / "README.md").read_text()
    start = readme.index("```toml\n", readme.index("**Experiment files**")) + len("```toml\n")
    block = readme[start : readme.index("```\n", start)]
    assert block == (REPO / "experiments" / "table1.toml").read_text()


def test_every_test_docs_safety_names_exists():
    """docs/safety.md ties each requirement to tests by `file::name` (a bare `::name` is in
    the file named before it; `*` ends a prefix): each must be a test in that file."""
    import re

    text = (REPO / "docs" / "safety.md").read_text()
    files = {p.name: p for p in REPO.glob("**/*.rs") if "target" not in p.parts}
    files |= {p.name: p for p in REPO.glob("**/test_*.py") if ".venv" not in p.parts[-4:]}
    checked, previous = 0, None
    for ref in re.findall(r"`([\w./-]*)::(\w+\*?)`", text):
        where, name = ref
        if where and not where.endswith((".rs", ".py")):
            continue  # a Rust path such as Corrector::new, not a test
        path = (REPO / where) if "/" in where else files.get(where) if where else previous
        assert path is not None and path.is_file(), ref
        previous = path
        body = path.read_text()
        pattern = rf"(def|fn) {re.escape(name.rstrip('*'))}" + ("" if name.endswith("*") else r"\b")
        assert re.search(pattern, body), (str(path), name)
        checked += 1
    assert checked >= 20, checked


def _console_scripts() -> dict[str, str]:
    import tomllib

    project = tomllib.loads((REPO / "python-sim" / "pyproject.toml").read_text())["project"]
    return project["scripts"]


@pytest.mark.parametrize("tool", sorted(_console_scripts()))
def test_every_python_tool_says_its_version_with_the_git_revision(tool, capsys):
    import importlib

    module, func = _console_scripts()[tool].split(":")
    try:
        main = getattr(importlib.import_module(module), func)
    except ImportError as e:  # the rerun bridge lives in .venv-viz
        pytest.skip(f"{tool}: {e}")
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert " (git " in out and "unknown" not in out, out
