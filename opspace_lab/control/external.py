"""Your own controller beside the paper's eight: a law in a Python file that the operator names on the command
line (`--law FILE.py:ClassName`), loaded here and run by the lab's closed loop in place of a built-in law.

A law is not one of the paper's eight (it has no catalog row): it is named by a `LawSpec` (the file and the
class), tagged "law:ClassName" in results, tables, recordings and the live lab, and built by
law_state.build_controller into an adapter (law_state.ExternalController) with the Controller's per-step
interface, so that every study and the live Arm take it through the one Runner step. A file is only ever opened from a LawSpec the command line made
(parse_law); nothing a browser sends names one (server.controls offers the laws the operator loaded).

The contract (docs/own-controller.md; law_state.Law's docstring): the class takes no constructor arguments and
has `command(self, s) -> tau` (7 joint torques [N m]) and optionally `reset(self, s)`; `s` is a LawState. Class
attributes: `gains_from` (the built-in controller 1-8 whose Section 6.1 gains `s.gains` holds; default 5) and
`null_space` (None, "projected" or "consistent": the null-space property it claims, which check-law measures).
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

from .catalog import CONTROLLERS, controller_info

LAW_PREFIX = "law:"
NULL_SPACE_CLAIMS = (None, "projected", "consistent")  # eq. (46)'s (I - J^+ J) projection; eqs. (55), (60), (64)
DEFAULT_GAINS_FROM = 5  # the paper's recommendation (Section 7): Kp, Kd, Ko, Ka, a torque null space


class LawError(ValueError):
    """A law that cannot be loaded, or that raised or returned a wrong torque: the message names the file, the
    class, the control step and the value, never the lab's own traceback."""


@dataclass(frozen=True)
class LawSpec:
    """A law named on the command line: `path` (absolute) and `class_name`. Picklable: a worker process loads the
    file itself (load_law)."""

    path: str
    class_name: str

    @property
    def tag(self) -> str:
        """What results, recordings and the live lab call it: "law:ClassName"."""
        return LAW_PREFIX + self.class_name

    def __str__(self) -> str:
        return f"{Path(self.path).name}:{self.class_name}"


def parse_law(text: str) -> LawSpec:
    """`FILE.py:ClassName` (the command line's --law) -> LawSpec, the class loaded and checked once here, so that
    a wrong file or class is an error naming it before anything runs."""
    file, sep, name = str(text).rpartition(":")
    if not sep or not file or not name:
        raise LawError(f"--law {text!r}: expected FILE.py:ClassName, e.g. examples/07_own_controller_5.py:"
                       "SimplifiedAcceleration")
    path = Path(file).expanduser()
    if path.suffix != ".py":
        raise LawError(f"--law {text!r}: {file!r} is not a Python file (FILE.py:ClassName)")
    if not path.is_file():
        raise LawError(f"--law {text!r}: no such file {str(path)!r}")
    if not name.isidentifier():
        raise LawError(f"--law {text!r}: {name!r} is not a class name")
    spec = LawSpec(str(path.resolve()), name)
    load_law(spec)
    return spec


_LOADED: dict[tuple[str, str], tuple[type, str]] = {}  # (path, class) -> (the class, the file's sha256)


def _module_of(path: Path, digest: str):
    """Execute the file as a module of its own (sys.modules: dataclasses and pickling find it)."""
    name = f"opspace_lab_law_{digest[:16]}"
    if name in sys.modules:
        return sys.modules[name]
    where = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(where)
    sys.modules[name] = module
    try:
        where.loader.exec_module(module)
    except SyntaxError as err:
        del sys.modules[name]
        raise LawError(f"{path.name}, line {err.lineno}: SyntaxError: {err.msg}") from None
    except Exception as err:
        del sys.modules[name]
        raise LawError(f"{path.name}: importing it raised {failure(err, str(path))}") from None
    return module


def load_law(spec: LawSpec) -> type:
    """The law's class, loaded once per process and checked against the contract (LawError naming what is
    wrong: no such class, no command, a bad gains_from or null_space)."""
    key = (spec.path, spec.class_name)
    if key in _LOADED:
        return _LOADED[key][0]
    path = Path(spec.path)
    try:
        source = path.read_bytes()
    except OSError as err:
        raise LawError(f"law file {spec.path!r} cannot be read ({err.strerror or err})") from None
    digest = hashlib.sha256(source).hexdigest()
    module = _module_of(path, digest)
    cls = getattr(module, spec.class_name, None)
    if not isinstance(cls, type):
        found = sorted(n for n, v in vars(module).items() if isinstance(v, type) and v.__module__ == module.__name__)
        raise LawError(f"{path.name} has no class {spec.class_name!r}; classes in it: {', '.join(found) or 'none'}")
    if not callable(getattr(cls, "command", None)):
        raise LawError(f"{spec}: the class has no method command(self, s) returning the 7 joint torques")
    if getattr(cls, "reset", None) is not None and not callable(cls.reset):
        raise LawError(f"{spec}: reset must be a method reset(self, s)")
    g = getattr(cls, "gains_from", DEFAULT_GAINS_FROM)
    if isinstance(g, bool) or g not in CONTROLLERS:
        raise LawError(f"{spec}: gains_from = {g!r}; allowed: the number of a built-in controller, 1-8")
    claim = getattr(cls, "null_space", None)
    if claim not in NULL_SPACE_CLAIMS:
        raise LawError(f"{spec}: null_space = {claim!r}; allowed: None, 'projected' (eq. (46)'s (I - J^+ J) "
                       "projection) or 'consistent' (dynamically consistent, eqs. (55), (60), (64))")
    _LOADED[key] = (cls, digest)
    return cls


def failure(err: BaseException, path: str) -> str:
    """`Type: message`, and the law file's deepest line in the traceback ("(mine.py, line 14: return 1 / 0)")."""
    text = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    frames = [f for f in traceback.extract_tb(err.__traceback__) if f.filename == path]
    if frames:
        f = frames[-1]
        text += f" ({Path(path).name}, line {f.lineno}" + (f": {f.line.strip()})" if f.line else ")")
    return text


# -- a controller key: a built-in's number or a law ------------------------------------------------------------
def is_law(c) -> bool:
    """A LawSpec or a law's tag ("law:ClassName")."""
    return isinstance(c, LawSpec) or (isinstance(c, str) and c.startswith(LAW_PREFIX))


def controller_key(c):
    """A LawSpec as it is; anything else the number of a built-in controller (controller_info's ValueError)."""
    return c if isinstance(c, LawSpec) else controller_info(c).number


def tag_of(c):
    """What a result or a table calls a controller: its number 1-8, or "law:ClassName"."""
    return c.tag if isinstance(c, LawSpec) else c


def short_name(c) -> str:
    """The class name of a law (spec or tag), the catalog's short name of a built-in."""
    if isinstance(c, LawSpec):
        return c.class_name
    return c[len(LAW_PREFIX):] if is_law(c) else CONTROLLERS[c].name


def display(c) -> str:
    """'5 simplified_accel' or 'MyLaw': a table's column, a leaderboard's row, an arm's label."""
    return short_name(c) if is_law(c) else f"{c} {CONTROLLERS[c].name}"


def column(c) -> str:
    """'(5) simplified_accel' or '(law) MyLaw': a study's table column or plot legend."""
    return f"(law) {short_name(c)}" if is_law(c) else f"({c}) {CONTROLLERS[c].name}"


def order_key(c) -> tuple:
    """Sort the eight by number, then the laws by name."""
    return (1, short_name(c)) if is_law(c) else (0, int(c))


def file_part(c) -> str:
    """A recording's file name part: c5, or law-MyLaw."""
    return f"law-{short_name(c)}" if is_law(c) else f"c{c}"


def law_label(spec: LawSpec) -> str:
    """The first line of the class's docstring (its class name if it has none)."""
    doc = (load_law(spec).__doc__ or "").strip()
    return doc.splitlines()[0].strip() if doc else spec.class_name


def describe(key) -> dict:
    """What a recording's settings say of the controller: number or tag, short name, label; for a law its file,
    class, the file's sha256 (which version ran), gains_from and null-space claim."""
    if not isinstance(key, LawSpec):
        info = controller_info(key)
        return {"controller": info.number, "controller_name": info.name, "controller_label": info.label}
    cls = load_law(key)
    law = {"file": key.path, "class": key.class_name, "sha256": _LOADED[(key.path, key.class_name)][1],
           "gains_from": getattr(cls, "gains_from", DEFAULT_GAINS_FROM), "null_space": getattr(cls, "null_space", None)}
    return {"controller": key.tag, "controller_name": key.class_name, "controller_label": law_label(key), "law": law}


def gains_for(key, setting: str = "high", robot=None):
    """The paper's gains (Section 6.1) at `setting` for a built-in controller, or for a law those of its
    `gains_from` controller."""
    from .gains import paper_gains

    if isinstance(key, LawSpec):
        key = getattr(load_law(key), "gains_from", DEFAULT_GAINS_FROM)
    return paper_gains(key, setting, robot)

