"""The house's layout: imports run one way between the parts, and there is no import circle anywhere.

model <- control, plant, record <- run <- studies, identify <- live <- server <- lessons <- cli, perf (the package's top
level).
A part may import itself and any part of a lower rank; parts of one rank do not import each other. Every import
counts, also one inside a function: a deferred import hides a circle, it does not remove it."""

import ast
import functools
import importlib.util
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import opspace_lab as osl

PACKAGE = Path(osl.__file__).resolve().parent
RANK = {"model": 0, "control": 1, "plant": 1, "record": 1, "run": 2, "studies": 3, "identify": 3, "live": 4,
        "server": 5, "lessons": 6}
TOP = 7  # cli.py, __main__.py, __init__.py and the perf package (the benchmarks)


def modules(root: Path) -> dict[str, Path]:
    """Dotted name (without the root package) -> file, for every module and package under root."""
    out = {}
    for path in root.rglob("*.py"):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def type_only(tree: ast.AST) -> set[ast.AST]:
    """The import nodes under `if TYPE_CHECKING:`: read by the type checker, never run."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            out |= {n for stmt in node.body for n in ast.walk(stmt) if isinstance(n, (ast.Import, ast.ImportFrom))}
    return out


def import_graph(root: Path, name: str, typing: bool = True) -> dict[str, set[str]]:
    """module -> the modules of package `name` it imports (relative and absolute, at any depth of the file);
    typing=False leaves out the type-only imports (under `if TYPE_CHECKING:`)."""
    mods = modules(root)
    graph = {}
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        here = mod.split(".") if mod else []
        package = here if is_pkg else here[:-1]
        deps = set()
        tree = ast.parse(path.read_text(), str(path))
        skip = set() if typing else type_only(tree)
        for node in ast.walk(tree):
            if node in skip:
                continue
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
    """No circle among the imports that run; a type-only import (a command's `apply(self, lab: Lab)`) may point
    back, since it never runs (it still counts for the order between parts)."""
    assert circles(import_graph(PACKAGE, "opspace_lab", typing=False)) == []


def test_the_headless_lab_lessons_and_the_headless_example_load_no_viser():
    """live/ is the lab without its page: importing it, the lessons (run headless in sim time) or example 06 loads
    neither viser nor segno (the QR code); server/ does (the check can fail)."""
    code = ("import sys, runpy; import opspace_lab.live, opspace_lab.lessons, opspace_lab.lessons.runner; "
            "runpy.run_path(sys.argv[1], run_name='not_main'); "
            "print(sorted(m for m in ('viser', 'segno') if m in sys.modules)); import opspace_lab.server; "
            "print(sorted(m for m in ('viser', 'segno') if m in sys.modules))")
    example = ROOT / "examples" / "06_three_arms_headless.py"
    out = subprocess.run([sys.executable, "-c", code, str(example)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:2] == ["[]", "['segno', 'viser']"]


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
        "control/law.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .target import T\n",
        "control/target.py": "from . import law\n",
    }.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    graph = import_graph(root, "pkg")
    assert order_violations(graph) == ["model.robot (model) imports run.runner (run)"]
    assert sorted(circles(graph)) == [["control.gains", "control.registry"], ["control.law", "control.target"],
                                      ["model.robot", "run.runner"]]
    assert sorted(circles(import_graph(root, "pkg", typing=False))) == [["control.gains", "control.registry"],
                                                                       ["model.robot", "run.runner"]]



# -- viser's and rerun's private internals, and tests importing tests -------------------------------------------
ROOT = PACKAGE.parent
LIBRARIES = ("viser", "rerun", "rerun_bindings")
COMPAT = ("opspace_lab/server/_viser_compat.py", "opspace_lab/record/_rerun_compat.py", "tests/test_compat.py")


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _defines(tree: ast.AST, any_owner: bool) -> set[str]:
    """The names a source defines: functions, classes, variables, and attributes it sets on `self` or `cls`
    (on anything, with any_owner: how a library's own source is read)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and (
                any_owner or isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
            out.add(node.attr)
    return out


def our_files() -> list[Path]:
    return sorted(p for d in ("opspace_lab", "tests") for p in (ROOT / d).rglob("*.py")
                  if p.relative_to(ROOT).as_posix() not in COMPAT)


def declared_private(path: Path) -> tuple:
    """A compat module's PRIVATE: the (where, name) pairs of the library it relies on (read, not imported)."""
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["PRIVATE"]:
            return ast.literal_eval(node.value)
    raise AssertionError(f"{path} declares no PRIVATE")


@functools.lru_cache(maxsize=1)
def flagged_names() -> frozenset[str]:
    """The private names taken for viser's or rerun's wherever they are read: every single-underscore name the
    installed libraries' sources define and the lab does not, and always those the compat modules declare."""
    library = set()
    for name in LIBRARIES:
        top = Path(importlib.util.find_spec(name).origin).parent
        for path in [*top.rglob("*.py"), *top.rglob("*.pyi")]:
            library |= {n for n in _defines(ast.parse(path.read_text(encoding="utf-8")), True) if _private(n)}
    ours = set().union(*(_defines(ast.parse(p.read_text()), False) for p in our_files()))
    declared = {n for path in COMPAT[:2] for _, n in declared_private(ROOT / path) if _private(n)}
    return frozenset((library - ours) | declared)


def _root(node: ast.AST) -> str | None:
    """The name an expression's chain of attributes, calls and subscripts starts from (`rr` of rr.a.b().c)."""
    while isinstance(node, (ast.Attribute, ast.Call, ast.Subscript)):
        node = node.func if isinstance(node, ast.Call) else node.value
    return node.id if isinstance(node, ast.Name) else None


def _library_bindings(tree: ast.AST) -> set[str]:
    """The names a source binds to viser's or rerun's modules and objects by importing them."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.asname or a.name.split(".")[0] for a in node.names if a.name.split(".")[0] in LIBRARIES}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module.split(".")[0] in LIBRARIES:
            out |= {a.asname or a.name for a in node.names}
    return out


def private_uses(tree: ast.AST, flagged=frozenset()) -> list[str]:
    """Where a source reaches into viser's or rerun's internals, as "line: what"; see the test below."""
    libs, out = _library_bindings(tree), []
    for node in ast.walk(tree):
        what = None
        if isinstance(node, ast.Import):
            what = next((a.name for a in node.names if a.name.split(".")[0] in LIBRARIES
                         and any(map(_private, a.name.split(".")))), None)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module.split(".")[0] in LIBRARIES:
            if any(map(_private, node.module.split("."))) or any(_private(a.name) for a in node.names):
                what = f"from {node.module} import {', '.join(a.name for a in node.names)}"
        elif isinstance(node, ast.Attribute):
            root = _root(node.value)
            if _private(node.attr) and (root in libs or node.attr in flagged):
                what = ast.unparse(node)
            elif isinstance(node.ctx, (ast.Store, ast.Del)) and root in libs:
                what = f"{ast.unparse(node)} set"  # a library's class or module patched
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and len(node.args) >= 2
              and node.func.id in ("getattr", "setattr", "hasattr", "delattr")
              and isinstance(node.args[1], ast.Constant) and isinstance(node.args[1].value, str)):
            name, root = node.args[1].value, _root(node.args[0])
            if (_private(name) and (root in libs or name in flagged)) or (
                    node.func.id in ("setattr", "delattr") and root in libs):
                what = ast.unparse(node)
        if what:
            out.append(f"{node.lineno}: {what}")
    return sorted(out, key=lambda s: int(s.split(":")[0]))


def imports_of_test_modules(tree: ast.AST) -> list[str]:
    """Where a source imports a test module (tests/test_*.py; conftest and other helpers are not test modules)."""
    test_mod = re.compile(r"^(tests\.)?test_\w+$")
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [f"{node.lineno}: import {a.name}" for a in node.names if test_mod.match(a.name)]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if test_mod.match(mod) or (mod in ("tests", "") and any(a.name.startswith("test_") for a in node.names)):
                names = ", ".join(a.name for a in node.names)
                out.append(f"{node.lineno}: from {'.' * node.level}{mod} import {names}")
    return out


def test_only_the_compat_modules_touch_viser_s_and_rerun_s_internals():
    """Outside server/_viser_compat.py, record/_rerun_compat.py and tests/test_compat.py, no source under
    opspace_lab/ or tests/ (parsed with ast) reaches into viser or rerun. The rule, for every file:
      - no import of a private module or name of theirs (`from viser import _messages`, `import viser._x`);
      - no `X._y` (one leading underscore, not a dunder) where X starts from a name bound by importing viser or
        rerun (`rr._x`, `viser._messages`, `RecordingStream._from_native`);
      - no `obj._y` on any object where `_y` is a flagged name: one the installed viser's or rerun's sources
        define and the lab's own do not (an object's origin is not traced: a name of theirs, wherever it is read,
        is theirs: `handle._impl`, `gui_api._websock_interface`), and always the names the compat modules declare;
      - no assignment or deletion of an attribute of a library name (`rr.RecordingStream.__del__ = f`);
      - the same through getattr/hasattr/setattr/delattr with a constant name.
    A name the lab itself defines (a function, a variable, an attribute set on self or cls) is the lab's."""
    flagged = flagged_names()
    assert {"_impl", "_websock_interface", "_websock_server", "_from_native", "_log_to_stream"} <= flagged
    found = {p.relative_to(ROOT).as_posix(): private_uses(ast.parse(p.read_text(), str(p)), flagged)
             for p in our_files()}
    assert {k: v for k, v in found.items() if v} == {}


def test_no_test_module_imports_another():
    """A helper two test modules share lives in conftest.py or tests/support.py, not in one of them."""
    found = {p.name: imports_of_test_modules(ast.parse(p.read_text(), str(p))) for p in (ROOT / "tests").rglob("*.py")}
    assert {k: v for k, v in found.items() if v} == {}


def test_the_private_and_test_import_checks_catch_planted_examples():
    """The two checks above could fail: on a planted source with each kind of reach into the libraries, and on
    test imports of each form; a clean source (its own `self._x`, the libraries' public names) passes."""
    bad = textwrap.dedent("""\
        import viser
        import rerun as rr
        from viser import _messages
        from rerun.recording_stream import RecordingStream
        import viser._client_autobuild

        def f(app, handle, ws):
            rr._private_helper()
            uuid = handle._impl.uuid
            value = app.gains["Kp"]._impl.value
            RecordingStream.__del__ = None
            getattr(handle, "_websock_interface")
            ws._handle_incoming_message = f
            return viser._messages
        """)
    assert private_uses(ast.parse(bad), flagged_names()) == [
        "3: from viser import _messages", "5: viser._client_autobuild", "8: rr._private_helper",
        "9: handle._impl", "10: app.gains['Kp']._impl", "11: RecordingStream.__del__ set",
        "12: getattr(handle, '_websock_interface')", "13: ws._handle_incoming_message", "14: viser._messages"]
    clean = textwrap.dedent("""\
        import viser

        class Mine:
            def __init__(self):
                self._lock, self._arms = None, []

            def serve(self):
                return viser.ViserServer, self._lock, self._arms, viser.__version__
        """)
    assert private_uses(ast.parse(clean), flagged_names()) == []
    imports = textwrap.dedent("""\
        from tests.test_server import Client
        import tests.test_segments
        from .test_recording import merged
        from tests import test_sides, support
        from tests.conftest import wait_for
        from tests.support import Clock
        """)
    assert imports_of_test_modules(ast.parse(imports)) == [
        "1: from tests.test_server import Client", "2: import tests.test_segments",
        "3: from .test_recording import merged", "4: from tests import test_sides, support"]
