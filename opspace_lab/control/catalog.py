"""The paper's eight controllers (Section 3), one declarative row each: number, short name, the paper's name,
family, the equations the law implements, its gains of Section 6.1, and its lesson (what it does, what to try).

The one place a controller is described. Everything else is derived from these rows: `CONTROLLERS`, `LESSONS`,
`paper_gains` (gains.py), the law classes' registration (law.register checks each class against its row), and
the gains table of docs/controllers.md (`table_markdown`). A row is checked when it is built, so a row without a lesson,
gains or equations fails at import. A pure table (no numpy, numba or pinocchio): the CLI reads it at start.

The set of built-ins is these rows' keys, not the paper's eight: a further row (number 9, ...) with its law class
(law.register) is a built-in everywhere (the studies, run_experiment, the bench's tables, where the paper's
columns have no value for it: studies.bench.PAPER_TABLE1 is keyed by number). tests/test_ninth_controller.py
registers one."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

FAMILIES = ("velocity", "acceleration", "force")  # Sections 3.1, 3.2, 3.3

# Section 6.1: the high task-space gains (low = high / 2); the acceleration-level families add Kd = sqrt(Kp),
# Ka = sqrt(Ko).
VELOCITY_KP, VELOCITY_KO = 10.0, 50.0  # controllers 1-2 [1/s]
ACCEL_KP, ACCEL_KO = 50.0, 1000.0  # controllers 3-8 [1/s^2]
HSU_KO = 400.0  # footnote 4: controller 3 needed a lower orientation gain
UNIFORM_NULL_GAIN = 50.0  # Section 6.1: null-space gain of the M-premultiplied null spaces (3, 4, 8) [1/s]
# Our choice (the paper gives no alpha): see docs/controllers.md, "Choices where the paper is open".
ALPHA_VELOCITY = 1.0  # controllers 1-3: xi_1 = -alpha grad g is a velocity [1/s per unit weight]
ALPHA_TORQUE = 1.0  # controllers 5-7: torque null space [N m/rad per unit weight]
ALPHA_ACCEL = 20.0  # controllers 4, 8: acceleration null space premultiplied by M [1/s^2 per unit weight]

# The three kinds of null-space command (Section 3): kind -> (alpha, K_qd or None for the robot's joint servo
# damping, what docs/controllers.md says).
NULL_SPACES: dict[str, tuple[float, float | None, str]] = {
    "velocity": (ALPHA_VELOCITY, None, "a velocity, xi_1 = -alpha grad g: alpha = 1 [1/s]"),
    "torque": (ALPHA_TORQUE, None, "a torque: Kq,d = SL's [N m s/rad], alpha = 1 [N m/rad]"),
    "acceleration": (ALPHA_ACCEL, UNIFORM_NULL_GAIN, "an acceleration, times M: Kq,d = 50 [1/s], alpha = 20 [1/s^2]"),
}


@dataclass(frozen=True)
class PaperGains:
    """One controller's high gains of Section 6.1; the low setting halves Kp and Ko."""

    Kp: float  # task position stiffness: [1/s] (velocity family) or [1/s^2]
    Ko: float  # task orientation stiffness, same units
    null_space: str  # a key of NULL_SPACES: alpha and K_qd
    KN: float = 0.0  # Hsu et al.'s null-space velocity gain, eq. (28) [1/s] (controller 3 only)
    source: str = "Section 6.1"
    servo: str = ""  # the joint servo's gains, where the law has one (controllers 1, 2)


@dataclass(frozen=True)
class ControllerInfo:
    """One controller: who it is in the paper, what it implements, its gains and its lesson. Checked when built."""

    number: int  # its number: the paper's 1-8 for the paper's eight, a further row's own (9, ...)
    name: str  # short identifier, usable on the command line
    label: str  # the paper's name
    family: str  # one of FAMILIES
    equations: str  # the paper's equations the law implements, "eqs. (43)-(46)"; its class docstring cites them
    gains: PaperGains | None = None  # Section 6.1
    does: str = ""  # the lesson panel: what it does (names its equations)
    tries: str = ""  # the lesson panel: what to try

    def __post_init__(self):
        def bad(field: str, allowed: str):
            raise ValueError(f"controller {self.number!r} ({self.name!r}): {field} must be {allowed}, "
                             f"got {getattr(self, field)!r}")

        if not isinstance(self.number, int) or isinstance(self.number, bool) or self.number < 1:
            bad("number", "an int >= 1")
        if not isinstance(self.name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", self.name):
            bad("name", "a lower-case identifier")
        if not isinstance(self.label, str) or not self.label.strip():
            bad("label", "the paper's name")
        if self.family not in FAMILIES:
            bad("family", f"one of {', '.join(FAMILIES)}")
        if not isinstance(self.equations, str) or not re.fullmatch(r"eqs?\. \(\d+\).*", self.equations):
            bad("equations", "the paper's equations, as 'eqs. (43)-(46)'")
        g = self.gains
        if not isinstance(g, PaperGains):
            bad("gains", "a PaperGains (Section 6.1)")
        for key in ("Kp", "Ko", "KN"):
            v = getattr(g, key)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 or (key != "KN" and v == 0):
                raise ValueError(f"controller {self.number} ({self.name}): gains.{key} must be a finite number "
                                 f"{'>= 0' if key == 'KN' else '> 0'}, got {v!r}")
        if g.null_space not in NULL_SPACES:
            raise ValueError(f"controller {self.number} ({self.name}): gains.null_space must be one of "
                             f"{', '.join(NULL_SPACES)}, got {g.null_space!r}")
        for key in ("does", "tries"):  # the lesson
            v = getattr(self, key)
            if not isinstance(v, str) or len(v.strip()) < 20:
                bad(key, "the lesson's sentence (20 characters or more)")
        if "eq" not in self.does.lower():
            bad("does", "a sentence that names its equations")

    @property
    def lesson(self) -> tuple[str, str]:
        """(what it does, what to try): the browser lab's lesson panel."""
        return self.does, self.tries


def catalog(*rows: ControllerInfo) -> dict[int, ControllerInfo]:
    """The rows by number: each a ControllerInfo (checked when built), numbers and names unique."""
    out: dict[int, ControllerInfo] = {}
    for row in rows:
        if not isinstance(row, ControllerInfo):
            raise ValueError(f"a catalog row must be a ControllerInfo, got {type(row).__name__}")
        clash = [r for r in out.values() if r.number == row.number or r.name == row.name]
        if clash:
            raise ValueError(f"controller {row.number} ({row.name}) clashes with {clash[0].number} "
                             f"({clash[0].name}): numbers and names must be unique")
        out[row.number] = row
    return out


_TORQUE = PaperGains(ACCEL_KP, ACCEL_KO, "torque")
_ACCEL = PaperGains(ACCEL_KP, ACCEL_KO, "acceleration")

# The lessons after docs/controllers.md's table of the eight and the paper's Section 7.
CONTROLLERS: dict[int, ControllerInfo] = catalog(
    ControllerInfo(
        1, "velocity_integrated", "Velocity-based control with joint velocity integration", "velocity",
        "eqs. (10)-(14)", PaperGains(VELOCITY_KP, VELOCITY_KO, "velocity", servo="joint PD on q_r: SL's Kq,p, Kq,d"),
        does="Eq. (11) turns the task error into joint velocities; their integral is a joint reference q_r (eq. "
             "(13)) that a joint PD servo with inverse dynamics follows (eq. (14)).",
        tries="push the elbow: the joint servo holds q_r, so the arm springs back stiffly (the paper's least "
              "compliant null space). Compare with 5. Then set Controller 1's reference to anchored (q_r restarted "
              "at the measured q every tick, as SL's 2019 port of the task does): no integral, and it yields about "
              "as much as 2."),
    ControllerInfo(
        2, "velocity", "Velocity-based control without joint velocity integration", "velocity",
        "eqs. (10)-(12), (23)", PaperGains(VELOCITY_KP, VELOCITY_KO, "velocity", servo="Kq,d = SL's"),
        does="As 1 without the integrated reference (eq. (23)): inverse dynamics of q_r-ddot, a numerical "
             "derivative of eq. (11), plus joint damping toward q_r-dot.",
        tries="raise Kp: through the numerical derivative it acts as damping too (Section 7), and too much of it "
              "makes the arm unstable (the lab resets it)."),
    ControllerInfo(
        3, "hsu", "Acceleration-based control (Hsu et al. 1989)", "acceleration",
        "eqs. (26), (32)-(35)", PaperGains(ACCEL_KP, HSU_KO, "velocity", KN=UNIFORM_NULL_GAIN,
                                           source="Section 6.1, footnote 4"),
        does="Eqs. (32)-(35): a reference joint acceleration whose null-space term uses the derivative of the "
             "pseudo-inverse J^+, taken numerically.",
        tries="switch the preset to sarcos: its noisy numerical derivatives made it the hardest to tune on the "
              "robot."),
    ControllerInfo(
        4, "simplified_accel_m", "Simplified acceleration control var. 1 (with M in the null space)",
        "acceleration", "eqs. (38)-(40)", _ACCEL,
        does="Eqs. (38)-(40): the task follows eq. (41) exactly when M is right; the null-space command is an "
             "acceleration, multiplied by M.",
        tries="push the elbow and compare with 5, whose null-space command is a torque; then raise model_error."),
    ControllerInfo(
        5, "simplified_accel", "Simplified acceleration control var. 2 (without M in the null space)",
        "acceleration", "eqs. (43)-(46)", _TORQUE,
        does="Eqs. (43)-(46), the paper's recommendation: task feedback through M J^+, the null-space term a "
             "torque.",
        tries="push the elbow: it gives way (a compliant null space) and the hand is knocked a few cm off the "
              "figure 8 too (eq. (48): the null space leaks into the task), back within a second; under 1 the "
              "elbow springs back stiffly."),
    ControllerInfo(
        6, "gauss", "Gauss control (Khatib 1987)", "force", "eqs. (50)-(56)", _TORQUE,
        does="Eqs. (50)-(56): the inertia-weighted pseudo-inverse decouples the task dynamics; C + g are "
             "compensated in task space only.",
        tries="compare the elbow's displacement with 7: here gravity's null-space part is left uncompensated (at "
              "rest tau = J^T J-bar^T g, not g)."),
    ControllerInfo(
        7, "dyn_decoupling", "Dynamical decoupling control var. 1 (without M in the null space)", "force",
        "eqs. (58)-(60)", _TORQUE,
        does="Eqs. (58)-(60): as 6 with C + g compensated in joint space, and a torque null space.",
        tries="compare the elbow with 6; then raise model_error: like 6 and 8 it needs an accurate M."),
    ControllerInfo(
        8, "dyn_decoupling_m", "Dynamical decoupling control var. 2 (with M in the null space)", "force",
        "eqs. (63)-(66)", _ACCEL,
        does="Eqs. (63)-(66): as 7, the null-space command an acceleration multiplied by M (simple null-space "
             "dynamics, eq. (68)).",
        tries="push the elbow and compare its return with 7."),
)

# The browser lab's lesson panel, per controller: (what it does, what to try).
LESSONS: dict[int, tuple[str, str]] = {n: info.lesson for n, info in CONTROLLERS.items()}


def controller_info(key) -> ControllerInfo:
    """Look a controller up by its number (a key of CONTROLLERS, int or digit string) or its name."""
    if isinstance(key, ControllerInfo):
        return key
    if isinstance(key, str) and key.strip().isdigit():
        key = int(key)
    if isinstance(key, int) and not isinstance(key, bool) and key in CONTROLLERS:
        return CONTROLLERS[key]
    for info in CONTROLLERS.values():
        if key == info.name:
            return info
    allowed = ", ".join(f"{i.number} ({i.name})" for i in CONTROLLERS.values())
    raise ValueError(f"unknown controller {key!r}; allowed: {allowed}")


def table_markdown() -> str:
    """The gains table of docs/controllers.md, from the rows: number, name, the paper's name, equations, gains."""
    lines = ["| # | name | the paper's name | equations | task gains (high; low = half) | null space |",
             "|---|---|---|---|---|---|"]
    for i in CONTROLLERS.values():
        g = i.gains
        assert g is not None  # every row has its gains (checked when built)
        unit = "1/s" if i.family == "velocity" else "1/s^2"
        task = f"Kp = {g.Kp:g}, Ko = {g.Ko:g} [{unit}]"
        if i.family != "velocity":  # Section 6.1: the acceleration-level laws' damping
            task += ", Kd = sqrt(Kp), Ka = sqrt(Ko)"
        if g.source != "Section 6.1":
            task += f" ({g.source.removeprefix('Section 6.1, ')})"
        null = "; ".join(s for s in (NULL_SPACES[g.null_space][2], f"K_N = {g.KN:g} [1/s]" if g.KN else "",
                                     g.servo) if s)
        eqs = i.equations.removeprefix("eqs. ")
        lines.append(f"| {i.number} | `{i.name}` | {i.label} | {eqs} | {task} | {null} |")
    return "\n".join(lines)
