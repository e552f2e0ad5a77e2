"""The house's layout: imports run one way between the parts, and there is no import circle anywhere.

model <- control, plant, record <- run <- studies, identify <- server <- cli, perf (the package's top level).
A part may import itself and any part of a lower rank; parts of one rank do not import each other. Every import
counts, also one inside a function: a deferred import hides a circle, it does not remove it."""

import ast
from pathlib import Path

import opspace_lab as osl

PACKAGE = Path(osl.__file__).resolve().parent
RANK = {"model": 0, "control": 1, "plant": 1, "record": 1, "run": 2, "studies": 3, "identify": 3, "server": 4}
TOP = 5  # cli.py, __main__.py, __init__.py and the perf package (the benchmarks)


def modules(root: Path) -> dict[str, Path]:
    """Dotted name (without the root package) -> file, for every module and package under root."""
    out = {}
    for path in root.rglob("*.py"):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def import_graph(root: Path, name: str) -> dict[str, set[str]]:
    """module -> the modules of package `name` it imports (relative and absolute, at any depth of the file)."""
    mods = modules(root)
    graph = {}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        here = mod.split(".") if mod else []
        package = here if is_pkg else here[:-1]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
                bases = [t.split(".")[1:] if t.split(".")[0] == name else None for t in targets]
                deps |= {".".join(b) for b in bases if b is not None}
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[:len(package) - (node.level - 1)] + (node.module.split(".") if node.module else [])
                elif node.module and node.module.split(".")[0] == name:
                    base = node.module.split(".")[1:]
                else:
                    continue
                for alias in node.names:  # `from pkg import module` imports the module
                    sub = ".".join(base + [alias.name])
                    deps.add(sub if sub in mods else ".".join(base))
        graph[mod] = {d for d in deps if d != mod}
    return graph


def part(mod: str) -> str:
    first = mod.split(".")[0]
    return first if first in RANK else "top"


def order_violations(graph) -> list[str]:
    bad = []
    for mod, deps in graph.items():
        for dep in deps:
            a, b = part(mod), part(dep)
            if a != b and RANK.get(b, TOP) >= RANK.get(a, TOP):
                bad.append(f"{mod or '__init__'} ({a}) imports {dep or '__init__'} ({b})")
    return sorted(bad)


def circles(graph) -> list[list[str]]:
    """The import circles: strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_imports_run_one_way_between_the_parts():
    graph = import_graph(PACKAGE, "opspace_lab")
    assert set(RANK) <= {part(m) for m in graph}, "every part of the layout exists"
    assert order_violations(graph) == []


def test_no_import_circle_between_or_inside_the_parts():
    assert circles(import_graph(PACKAGE, "opspace_lab")) == []


def test_the_top_level_holds_the_command_line_and_the_subpackages_only():
    """opspace_lab/ holds __init__, __main__ and cli; everything else lives in a subpackage (perf, the benchmarks,
    among them)."""
    assert sorted(p.name for p in PACKAGE.glob("*.py")) == ["__init__.py", "__main__.py", "cli.py"]
    assert (PACKAGE / "perf" / "__init__.py").is_file() and (PACKAGE / "perf" / "__main__.py").is_file()


def test_every_part_says_what_it_owns_and_may_import():
    for name in RANK:
        doc = ast.get_docstring(ast.parse((PACKAGE / name / "__init__.py").read_text()))
        assert doc and "May import" in doc, name


def test_the_checks_catch_a_reversed_import_and_a_circle(tmp_path):
    """The two checks above could fail: on a small package with a model -> run import and a circle in control."""
    root = tmp_path / "pkg"
    for rel, text in {
        "__init__.py": "",
        "model/__init__.py": "",
        "model/robot.py": "from ..run import runner\n",
        "run/__init__.py": "",
        "run/runner.py": "def f():\n    from pkg.model.robot import x\n",
        "control/__init__.py": "",
        "control/gains.py": "def g():\n    from .registry import y\n",
        "control/registry.py": "from . import gains\n",
    }.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    graph = import_graph(root, "pkg")
    assert order_violations(graph) == ["model.robot (model) imports run.runner (run)"]
    assert sorted(circles(graph)) == [["control.gains", "control.registry"], ["model.robot", "run.runner"]]

