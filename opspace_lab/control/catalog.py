"""The paper's eight controllers by number (Section 3): number, short name, the paper's name and family.

A pure table: gains, the laws, the studies and the GUI look controllers up here; the law classes themselves are
in `registry` (which `make_controller` builds from)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ControllerInfo:
    number: int  # the paper's number, 1-8
    name: str  # short identifier, usable on the command line
    label: str  # the paper's name
    family: str  # "velocity" (Section 3.1), "acceleration" (3.2) or "force" (3.3)


CONTROLLERS: dict[int, ControllerInfo] = {i.number: i for i in (
    ControllerInfo(1, "velocity_integrated", "Velocity-based control with joint velocity integration", "velocity"),
    ControllerInfo(2, "velocity", "Velocity-based control without joint velocity integration", "velocity"),
    ControllerInfo(3, "hsu", "Acceleration-based control (Hsu et al. 1989)", "acceleration"),
    ControllerInfo(4, "simplified_accel_m", "Simplified acceleration control var. 1 (with M in the null space)",
                   "acceleration"),
    ControllerInfo(5, "simplified_accel", "Simplified acceleration control var. 2 (without M in the null space)",
                   "acceleration"),
    ControllerInfo(6, "gauss", "Gauss control (Khatib 1987)", "force"),
    ControllerInfo(7, "dyn_decoupling", "Dynamical decoupling control var. 1 (without M in the null space)", "force"),
    ControllerInfo(8, "dyn_decoupling_m", "Dynamical decoupling control var. 2 (with M in the null space)", "force"),
)}


def controller_info(key) -> ControllerInfo:
    """Look a controller up by its paper number (1-8, int or digit string) or its name."""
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


# The browser lab's lesson panel: per controller, what it does and what to try (after README's table of the eight
# and the paper's Section 7). (what it does, what to try)
LESSONS: dict[int, tuple[str, str]] = {
    1: ("Eq. (11) turns the task error into joint velocities; their integral is a joint reference q_r (eq. (13)) "
        "that a joint PD servo with inverse dynamics follows (eq. (14)).",
        "push the elbow: the joint servo holds q_r, so the arm springs back stiffly (the paper's least compliant "
        "null space). Compare with 5. (Under sarcos, as SL ran it on the robot, q_r restarts at the measured q "
        "every tick: it then yields about as much as 2.)"),
    2: ("As 1 without the integrated reference (eq. (23)): inverse dynamics of q_r-ddot, a numerical derivative of "
        "eq. (11), plus joint damping toward q_r-dot.",
        "raise Kp: through the numerical derivative it acts as damping too (Section 7), and too much of it makes "
        "the arm unstable (the lab resets it)."),
    3: ("Eqs. (32)-(35): a reference joint acceleration whose null-space term uses the derivative of "
        "the pseudo-inverse J^+, taken numerically.",
        "switch the preset to sarcos: its noisy numerical derivatives made it the hardest to tune on the robot."),
    4: ("Eqs. (38)-(40): the task follows eq. (41) exactly when M is right; the null-space command is an "
        "acceleration, multiplied by M.",
        "push the elbow and compare with 5, whose null-space command is a torque; then raise model_error."),
    5: ("Eqs. (43)-(46), the paper's recommendation: task feedback through M J^+, the null-space term a torque.",
        "push the elbow: the hand stays on the figure 8 and the elbow gives way (a compliant null space); under 1 "
        "it springs back stiffly."),
    6: ("Eqs. (50)-(56): the inertia-weighted pseudo-inverse decouples the task dynamics; "
        "C + g are compensated in task space only.",
        "compare the elbow's displacement with 7: here gravity's null-space part is left uncompensated (at rest "
        "tau = J^T J-bar^T g, not g)."),
    7: ("Eqs. (58)-(60): as 6 with C + g compensated in joint space, and a torque null space.",
        "compare the elbow with 6; then raise model_error: like 6 and 8 it needs an accurate M."),
    8: ("Eqs. (63)-(66): as 7, the null-space command an acceleration multiplied by M "
        "(simple null-space dynamics, eq. (68)).",
        "push the elbow and compare its return with 7."),
}
