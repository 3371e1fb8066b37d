"""No import circles among the loop's modules (issue 16, "Python side").

``result`` and ``digital`` (the sampled loop's blocks) at the bottom, ``analysis`` above
``digital``, ``baselines`` above both, ``sampled`` (the sampled loop) above them and
``api`` (the continuous front door) on top. Two independent checks: the imports written
in the source (``ast``, module level and inside functions, followed through every other
module of the package), and what a fresh interpreter actually loads.
"""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "piezoloop"
LOOP_MODULES = ("api", "digital", "baselines", "analysis", "sampled", "result")


def _modules():
    mods = {}
    for path in SRC.rglob("*.py"):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        mods[name] = path
    return mods


def _targets(mods, current, node):
    """The package modules an import statement of module ``current`` names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in mods]
    package = current if mods[current].name == "__init__.py" else current.rsplit(".", 1)[0]
    for _ in range(node.level - 1):
        package = package.rsplit(".", 1)[0]
    base = (f"{package}.{node.module}" if node.module else package) if node.level else node.module
    out = []
    for alias in node.names:
        if f"{base}.{alias.name}" in mods:        # from . import digital
            out.append(f"{base}.{alias.name}")
        elif base in mods:                        # from .digital import x
            out.append(base)
    return out


def import_graph():
    """module -> the package modules it imports anywhere in its source (ast)."""
    mods = _modules()
    graph = {m: set() for m in mods}
    for m, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                graph[m].update(t for t in _targets(mods, m, node)
                                if t not in (m, "piezoloop"))
    return graph


def reachable(graph, start):
    seen, todo = set(), [start]
    while todo:
        for nxt in graph[todo.pop()]:
            if nxt not in seen:
                seen.add(nxt)
                todo.append(nxt)
    return seen


def test_the_graph_finds_a_circle_when_there_is_one():
    """The checker itself: a function-level import is an edge, and a circle is seen."""
    graph = import_graph()
    assert "piezoloop.sampled" in graph["piezoloop.api"]          # inside simulate()
    graph = {k: set(v) for k, v in graph.items()}
    graph["piezoloop.digital"].add("piezoloop.api")
    assert "piezoloop.digital" in reachable(graph, "piezoloop.digital")


def test_no_import_circle_among_the_loop_modules():
    graph = import_graph()
    for name in LOOP_MODULES:
        module = f"piezoloop.{name}"
        assert module in graph, module
        circle = module in reachable(graph, module)
        assert not circle, f"{module} imports itself back (through other modules)"
    # the bottom of the sampled loop imports none of the loop modules above it
    below = {f"piezoloop.{m}" for m in LOOP_MODULES}
    assert not reachable(graph, "piezoloop.digital") & below
    assert not reachable(graph, "piezoloop.result") & below


@pytest.mark.parametrize("name", LOOP_MODULES)
def test_each_loop_module_imports_alone_in_a_fresh_interpreter(name):
    """Importing one module alone works, and loads no loop module above it."""
    code = (f"import sys, json; import piezoloop.{name}; "
            f"print(json.dumps(sorted(m for m in sys.modules if m.startswith('piezoloop.'))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    loaded = set(json.loads(proc.stdout.strip().splitlines()[-1]))
    graph = import_graph()
    above = {f"piezoloop.{m}" for m in LOOP_MODULES} - reachable(graph, f"piezoloop.{name}")
    above.discard(f"piezoloop.{name}")
    assert not loaded & above, f"piezoloop.{name} loaded {sorted(loaded & above)}"
