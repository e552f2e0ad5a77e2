"""House rules read from the source (issue 23): small modules and functions, and a scene thread that reads the
lab's snapshots and nothing else of the lab."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "opspace_lab"
LONG_FUNCTIONS_ALLOWED = {("cli.py", "build_parser")}  # declarative: one add_argument per line
SCENE_THREAD = ("_scene_loop", "update_scene", "show_status", "_show")


def test_the_live_server_is_small():
    for name in ("live/lab.py", "server/app.py"):
        lines = len((PKG / name).read_text().splitlines())
        assert lines < 300, f"{name}: {lines} lines"


def test_no_function_is_over_80_lines():
    long = []
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 80 and (path.name, node.name) not in LONG_FUNCTIONS_ALLOWED:
                    long.append(f"{path.relative_to(PKG)}:{node.name} ({n} lines)")
    assert not long, long


def _lab_uses(fn: ast.FunctionDef) -> set[str]:
    """The attributes of `self.lab` a method touches."""
    return {n.attr for n in ast.walk(fn) if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Attribute)
            and n.value.attr == "lab" and isinstance(n.value.value, ast.Name) and n.value.value.id == "self"}


def test_the_scene_thread_reads_only_snapshots():
    methods = {}  # LabApp's (app.py) and its base's that draws the snapshots (mirror.py)
    for module, cls in (("app.py", "LabApp"), ("mirror.py", "Mirror")):
        tree = ast.parse((PKG / "server" / module).read_text())
        app = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls)
        methods.update({f.name: f for f in app.body if isinstance(f, ast.FunctionDef)})
    assert set(SCENE_THREAD) <= set(methods)
    for name in SCENE_THREAD:
        assert _lab_uses(methods[name]) <= {"snapshot", "fresh_snapshot"}, (name, _lab_uses(methods[name]))
    planted = ast.parse("def f(self):\n    return self.lab.arms[0].runner.t\n").body[0]
    assert _lab_uses(planted) == {"arms"}  # the check sees a read past the snapshot
