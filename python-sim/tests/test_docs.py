"""What a user reads matches the code: the docs show the real experiment file, not a reduced
copy that can drift, every relative link in the README and docs/ leads to a file, and every
Python tool answers `--version`."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def test_the_docs_show_the_shipped_table1_experiment():
    doc = (REPO / "docs" / "system.md").read_text()
    start = doc.index("```toml\n", doc.index("**Experiment files**")) + len("```toml\n")
    block = doc[start : doc.index("```\n", start)]
    assert block == (REPO / "experiments" / "table1.toml").read_text()


def test_every_relative_link_in_the_readme_and_docs_leads_to_a_file():
    import re

    pages = [REPO / "README.md", REPO / "ARCHITECTURE.md", *sorted((REPO / "docs").glob("*.md"))]
    checked = 0
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if re.match(r"[a-z]+:", target) or target.startswith("#"):
                continue  # a URL or an anchor
            path = (page.parent / target.split("#")[0]).resolve()
            assert path.exists(), f"{page.relative_to(REPO)} links to {target}, which is missing"
            checked += 1
    assert checked >= 20, checked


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
