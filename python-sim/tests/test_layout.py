"""The house stays simple (issue 37): no circle of imports between the files of the Python
package or of a Rust crate, and no function over 100 lines outside tests."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGE = REPO / "python-sim" / "src"
MAX_FUNCTION_LINES = 100


def strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """The graph's components of more than one node (Tarjan): each a circle of imports."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def python_modules() -> dict[str, Path]:
    out = {}
    for f in PACKAGE.rglob("*.py"):
        if f.name.endswith("_pb2.py"):
            continue
        parts = f.relative_to(PACKAGE).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


def python_imports(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the package's modules it imports, at the top or inside a function."""
    graph: dict[str, set[str]] = {}
    for name, f in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                # `from ikq_sim import arms` imports the module arms, not all of the package
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    deps.add(sub if sub in modules else node.module)
            elif isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def rust_crates() -> list[Path]:
    return sorted(p for p in (REPO / "services").glob("*/src") if p.is_dir()) + [REPO / "proto/src"]


def rust_uses(src: Path) -> dict[str, set[str]]:
    """Top-level module -> the crate's modules it names (`crate::x`), comments left out."""
    graph: dict[str, set[str]] = {}
    for f in src.rglob("*.rs"):
        module = f.relative_to(src).parts[0].removesuffix(".rs")
        text = re.sub(r"//[^\n]*", "", f.read_text())
        graph.setdefault(module, set()).update(
            set(re.findall(r"crate::([a-z_]+)", text)) - {module}
        )
    return graph


def test_python_modules_import_no_circle():
    circles = strongly_connected(python_imports(python_modules()))
    assert not circles, circles


def test_rust_modules_name_no_circle():
    for src in rust_crates():
        circles = strongly_connected(rust_uses(src))
        assert not circles, (src, circles)


def test_the_checks_find_a_circle():
    """The two checks above can fail: a circle of three is found, a chain is not."""
    assert strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == [["a", "b", "c"]]
    assert strongly_connected({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def rust_function_lengths(f: Path) -> list[tuple[int, str]]:
    """(lines, name) of each `fn` before the file's `#[cfg(test)]`, by brace counting."""
    lines = f.read_text().split("#[cfg(test)]")[0].splitlines()
    out = []
    for i, line in enumerate(lines):
        m = re.match(r"\s*(pub(\([a-z]+\))? )?(async )?(const )?fn (\w+)", line)
        if not m:
            continue
        depth, opened = 0, False
        for j in range(i, len(lines)):
            code = re.sub(r"//[^\n]*", "", lines[j])
            depth += code.count("{") - code.count("}")
            opened |= "{" in code
            if (opened and depth <= 0) or (not opened and code.rstrip().endswith(";")):
                break
        out.append((j - i + 1, m.group(5)))
    return out


def test_no_function_is_over_100_lines_outside_tests():
    long = []
    for src in rust_crates():
        for f in src.rglob("*.rs"):
            long += [(n, f"{f.relative_to(REPO)}::{name}") for n, name in rust_function_lengths(f)]
    python = [
        *PACKAGE.rglob("*.py"),
        *(REPO / "scripts").rglob("*.py"),
        *(REPO / "examples").rglob("*.py"),
    ]
    for f in python:
        if f.name.endswith("_pb2.py"):
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                long.append((n, f"{f.relative_to(REPO)}::{node.name}"))
    over = sorted((n, where) for n, where in long if n > MAX_FUNCTION_LINES)
    assert not over, over


# The package does the work; scripts/ only calls it (issue 37).
MAX_SCRIPT_LINES = 1200
# What assembling an episode takes: a script that imports one builds episodes itself instead of
# asking `ikq_sim.episode.LocalEpisodes` (or a `main` of the package) for them.
EPISODE_PARTS = {"ReachGymEnv", "ReachPegEnv", "MeasuredEnv", "run_episode", "CorrectedExecution"}


def script_imports(f: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(f.read_text())):
        if isinstance(node, ast.ImportFrom):
            names.update(a.name for a in node.names)
    return names


def test_scripts_stay_small_and_build_no_episode():
    scripts = [f for f in sorted((REPO / "scripts").iterdir()) if f.is_file()]
    lines = sum(len(f.read_text().splitlines()) for f in scripts)
    assert lines <= MAX_SCRIPT_LINES, f"scripts/ holds {lines} lines (at most {MAX_SCRIPT_LINES})"
    building = {
        f.name: sorted(script_imports(f) & EPISODE_PARTS) for f in scripts if f.suffix == ".py"
    }
    assert not {k: v for k, v in building.items() if v}, building


def test_the_script_check_sees_an_episode_built_by_hand(tmp_path):
    f = tmp_path / "s.py"
    f.write_text("from ikq_sim.env.gym_env import ReachGymEnv\nfrom ikq_sim.modes import Mode\n")
    assert script_imports(f) & EPISODE_PARTS == {"ReachGymEnv"}
