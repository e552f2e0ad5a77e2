"""Your own controller beside the paper's eight: a law in a Python file that the operator names on the command
line (`--law FILE.py:ClassName`), named and described here, run by the lab's closed loop in place of a built-in
law, always in a guest process of its own (control.guest: a law that hangs, exits or crashes touches no arm but
its own).

A law is not one of the paper's eight (it has no catalog row): it is named by a `LawSpec` (the file and the
class), tagged "law:ClassName" in results, tables, recordings and the live lab, and built by
law_state.build_controller into an adapter (law_state.ExternalController) with the Controller's per-step
interface, so that every study and the live Arm take it through the one Runner step. A file is only ever opened
from a LawSpec the command line made (parse_law); nothing a browser sends names one (server.controls offers the
laws the operator loaded).

The contract (docs/own-controller.md; law_state.Law's docstring): the class takes no constructor arguments and
has `command(self, s) -> tau` (7 joint torques [N m]) and optionally `reset(self, s)`; `s` is a LawState. Class
attributes: `gains_from` (the built-in controller 1-8 whose Section 6.1 gains `s.gains` holds; default 5) and
`null_space` (None, "projected" or "consistent": the null-space property it claims, which check-law measures).
"""

from __future__ import annotations

from pathlib import Path

from .catalog import CONTROLLERS, controller_info
from .guest import LawInfo, law_info
from .law_spec import DEFAULT_GAINS_FROM, LAW_PREFIX, NULL_SPACE_CLAIMS, LawError, LawSpec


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
    load_law(spec)  # in a guest: an import that fails, exits or hangs is a LawError here, named
    return spec


def load_law(spec: LawSpec) -> LawInfo:
    """What the law's class declares (gains_from, null_space, its docstring's line, the file's sha256), read by a
    guest process (control.guest) once per process: the file is never imported into the lab's own process.
    LawError naming what is wrong: no such class, no command, a bad gains_from or null_space, an import that
    raised, exited or hung."""
    return law_info(spec)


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
    return load_law(spec).label


def describe(key) -> dict:
    """What a recording's settings say of the controller: number or tag, short name, label; for a law its file,
    class, the file's sha256 (which version ran), gains_from and null-space claim."""
    if not isinstance(key, LawSpec):
        info = controller_info(key)
        return {"controller": info.number, "controller_name": info.name, "controller_label": info.label}
    declared = load_law(key)
    law = {"file": key.path, "class": key.class_name, "sha256": declared.sha256, "gains_from": declared.gains_from,
           "null_space": declared.null_space}
    return {"controller": key.tag, "controller_name": key.class_name, "controller_label": law_label(key), "law": law}


def gains_for(key, setting: str = "high", robot=None):
    """The paper's gains (Section 6.1) at `setting` for a built-in controller, or for a law those of its
    `gains_from` controller."""
    from .gains import paper_gains

    if isinstance(key, LawSpec):
        key = load_law(key).gains_from
    return paper_gains(key, setting, robot)



__all__ = ["DEFAULT_GAINS_FROM", "LAW_PREFIX", "NULL_SPACE_CLAIMS", "LawError", "LawInfo", "LawSpec", "column",
           "controller_key", "describe", "display", "file_part", "gains_for", "is_law", "law_label", "load_law",
           "order_key", "parse_law", "short_name", "tag_of"]
