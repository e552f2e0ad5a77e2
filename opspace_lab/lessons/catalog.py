"""The lessons: the paper taught in steps, each claim a number the lab measures (`opspace-lab lesson run NAME`).

Every bound was set from a run of this lab (ideal and sarcos presets, seed 0) with at least 10 % room (a bound
that the physics puts at the value itself is a claim about something else: the bound from the closed form, or
another measure), and is checked by tests/test_lessons.py, room included; where the lab does not show what the
paper says, the step says so (lessons robot_separates and model_error).
"""

from __future__ import annotations

from ..live.commands import EVERY_ARM, Push
from .model import (
    Action,
    Claim,
    Lesson,
    Pull,
    Release,
    Replay,
    Step,
    best,
    first,
    if_claims,
    measure,
    most,
    ratio,
    worst,
)

ALL = (1, 2, 3, 4, 5, 6, 7, 8)  # the paper's eight, as studies.bench.PAPER_CONTROLLERS (not imported: light)
PUSH_AT = 9.0  # [s] the elbow push on the slow figure 8: after its ramp (4 s) and a whole quiet cycle (4-8 s), so
#               that the page's elbow plot shows the push's doing alone (live.scoring.PushDisplacement)
ELBOW_LIFT = (0.0, 0.0, 0.15)
# A drag on the elbow as a class gives it, recorded in the live lab (a Lab, controller 5, ideal: the pointer moved
# 120 mm up and out over 0.6 s, held 0.4 s, let go; up to 24 N): replayed as its forces (Replay)
CLASS_DRAG = "drag_elbow.rrd"  # [m] a held pull on the elbow: the spring's pointer above where the link was
THROWN = 2.0  # a hand "thrown off" after a release: more than this many times as far off as when let go
FASTER = 1.1  # one step response "faster" than another: its mean offset less than the other's over this


def beats(winners, losers, window=(2, 10)) -> Claim:
    """Every controller of `winners` tracks better than every one of `losers` (RMS hand error over `window`)."""
    return Claim(f"{'/'.join(map(str, winners))} beat {'/'.join(map(str, losers))}", ratio(
        best("rms_position", losers, window), worst("rms_position", winners, window)), ">", 1.0)


def apart(a, b, by: float, window=(2, 10)) -> Claim:
    """Every controller of `a` tracks better than every one of `b` by more than `by`."""
    return Claim(f"{'/'.join(map(str, a))} beat {'/'.join(map(str, b))} by {by:g}x", ratio(
        best("rms_position", b, window), worst("rms_position", a, window)), ">", by)


def _thrown(c) -> Claim:  # after the release, the hand further off than when let go, by THROWN
    return Claim(f"{c}'s hand thrown off", ratio(measure("hand_pushed", c, (4.05, 7)),
                                                 measure("hand_pushed", c, (3.9, 4))), ">", THROWN)


def _faster(a, b) -> Claim:  # a's step response settles faster than b's: its mean offset less by FASTER
    return Claim(f"{a} faster than {b}", ratio(measure("offset", b, (0.5, 1.0)), measure("offset", a, (0.5, 1.0))),
                 ">", FASTER)

LESSONS = (
    Lesson("all_equal", "In simulation seven are equal and 5 is not", "With a perfect model seven of the eight "
           "laws of Section 3 track the slow figure 8 to a tenth of a millimetre; controller 5 alone keeps a "
           "residual of about 1.5 mm, the interference of its torque null space with the task (eq. (48)). (The "
           "name all_equal is kept for the command line: the lesson shows seven equal and the one exception.)",
           "Sections 3, 7; eq. (48)", (
        Step("Eight arms, the ideal plant", "Which controller tracks the figure 8 worst, and by how much?",
             "the hand error plot and the leaderboard", ALL, (
                 Claim("every controller but 5 tracks within 0.5 mm", worst("rms_position", (1, 2, 3, 4, 6, 7, 8),
                                                                           (2, 10)), "<", 0.5),
                 Claim("5's error is more than 10x the worst of the others: eq. (48)'s interference",
                       ratio(measure("rms_position", 5, (2, 10)), worst("rms_position", (1, 2, 3, 4, 6, 7, 8),
                                                                        (2, 10))), ">", 10.0)),
             duration=10.0, choices=most(("1", "4", "5", "8"),
                                         [measure("rms_position", c, (2, 10)) for c in (1, 4, 5, 8)])),)),
    Lesson("robot_separates", "On the robot they separate", "The paper's Table 1: on the real arm 1, 2 and 5 beat "
           "3, 4, 6, 7 and 8. SL's sensing and its identified model alone (sarcos) do not separate them; a plant "
           "drawn from SL's other identifications (the robot family, nothing fitted: docs/family.md) does, through "
           "a static gravity error; the fitted wrist torque error of sarcos_fit (fitted to Table 1's figure8_slow "
           "column) does too, by construction.", "Sections 6, 7; Table 1", (
        Step("The sourced sensing and model", "Do the controllers separate with SL's sensing and model alone?",
             "the leaderboard", (2, 3, 4, 5, 6, 7, 8), (
                 Claim("they do not: the worst is within 1.5x of the best (seeds 0-4: 1.341-1.342, a spread of "
                       "0.1 %; the paper's robot: 3.9x)", ratio(
                     worst("rms_position", (2, 3, 4, 5, 6, 7, 8), (2, 10)),
                     best("rms_position", (2, 3, 4, 5, 6, 7, 8), (2, 10))), "<", 1.5),),
             preset="sarcos", duration=10.0, choices=if_claims(("No: alike within 1.5x", "Yes"))),
        Step("A plant from SL's other identifications", "The plant is another identification of the same arm: "
             "which group wins?", "the leaderboard", ALL, (
                 Claim("split only: 1, 2 and 5 beat 3, 4, 6, 7 and 8 by more than 1.5x (Table 1's group split, "
                       "which a predictor of the group labels alone passes by construction; the order inside the "
                       "groups is not reproduced: docs/family.md)", ratio(
                     best("rms_position", (3, 4, 6, 7, 8), (2, 10)), worst("rms_position", (1, 2, 5), (2, 10))),
                     ">", 1.5),),
             preset="robot", duration=10.0,
             choices=first(("1, 2 and 5", "3, 4, 6, 7 and 8", "neither: they mix"),
                           (beats((1, 2, 5), (3, 4, 6, 7, 8)),), (beats((3, 4, 6, 7, 8), (1, 2, 5)),))),
        Step("The fitted preset", "With a 0.15 N m wrist torque error, which group wins?", "the leaderboard",
             (2, 3, 4, 5, 6, 7, 8), (
                 Claim("split only: 2 and 5 beat 3, 4, 6, 7 and 8 by more than 2x (the group split, fitted on "
                       "this task: it holds by construction)", ratio(
                     best("rms_position", (3, 4, 6, 7, 8), (2, 10)), worst("rms_position", (2, 5), (2, 10))),
                     ">", 2.0),),
             preset="sarcos_fit", duration=10.0,
             choices=first(("2 and 5", "3, 4, 6, 7 and 8", "neither: they mix"),
                           (beats((2, 5), (3, 4, 6, 7, 8)),), (beats((3, 4, 6, 7, 8), (2, 5)),))))),
    Lesson("null_space_compliance", "A compliant null space", "Push the elbow while the hand tracks the figure 8: "
           "controller 1's joint servo holds its reference stiffly; 5 and 6 command the null space as a torque and "
           "the elbow gives way (Extension 5).", "Sections 3.1, 3.2.2, 3.3; eqs. (14), (46), (56)", (
        Step("The elbow push under 1, 5 and 6", "Under which controller does the elbow give way most?",
             "the elbow plot and the red arrow", (1, 5, 6), (
                 Claim("under 5 the elbow moves more than 3x as far as under 1",
                       ratio(measure("elbow_pushed", 5), measure("elbow_pushed", 1)), ">", 3.0),
                 Claim("under 6 too", ratio(measure("elbow_pushed", 6), measure("elbow_pushed", 1)), ">", 3.0)),
             duration=13.0, actions=(Action(PUSH_AT, Push(arm=EVERY_ARM)),),
             choices=most(("1", "5", "6"), [measure("elbow_pushed", c) for c in (1, 5, 6)])),
        Step("A drag given in class, replayed on each arm", "The same hand pulls each elbow: which gives way?",
             "the elbow plot", (1, 5, 6), (
                 Claim("under 5 the elbow moves more than 3x as far as under 1",
                       ratio(measure("elbow_pushed", 5), measure("elbow_pushed", 1)), ">", 3.0),
                 Claim("under 6 too", ratio(measure("elbow_pushed", 6), measure("elbow_pushed", 1)), ">", 3.0)),
             duration=12.0, actions=(Action(PUSH_AT, Replay(CLASS_DRAG)),),
             choices=most(("1", "5", "6"), [measure("elbow_pushed", c) for c in (1, 5, 6)])))),
    Lesson("integrator_windup", "Controller 1's integrator winds up", "Eq. (13) integrates the joint reference, so "
           "eq. (15) holds an integral of the task error: hold the arm off its path and the integral grows until "
           "it has brought the hand back; let go and the wound-up integral throws the hand off. Controller 2 has "
           "no integral: held, its hand stays off; let go, it only returns.", "Section 3.1; eqs. (13), (15), (23)", (
        Step("A held pull on the elbow, then let go", "After the release, whose hand is thrown off its path?",
             "the hand error plot after the release", (1, 2), (
                 Claim("1's hand, back on its path at the end of the hold (the integral took up the pull), is "
                       "thrown more than 10x as far off after the release (the wound-up integral)",
                       ratio(measure("hand_pushed", 1, (4.05, 7)), measure("hand_pushed", 1, (3.9, 4))), ">", 10.0),
                 Claim("2's only returns: after the release it is never further off than when let go (within 10 %; "
                       "the ideal plant repeats exactly, a spread of 0)",
                       ratio(measure("hand_pushed", 2, (4.05, 7)), measure("hand_pushed", 2, (3.9, 4))), "<", 1.1),
                 Claim("while held, 1 is the stiffer by more than 3x",
                       ratio(measure("hand_pushed", 2, (1, 4)), measure("hand_pushed", 1, (1, 4))), ">", 3.0)),
             task="hold", duration=7.0,
             actions=(Action(1.0, Pull("R_EB", ELBOW_LIFT), controller=1), Action(4.0, Release())),
             choices=first(("both", "only 1's", "only 2's", "neither"), (_thrown(1), _thrown(2)), (_thrown(1),),
                           (_thrown(2),))),)),
    Lesson("gauss_gravity", "Gauss control compensates gravity in task space only", "Eq. (56): at rest the Gauss "
           "controller's torque is J^T J-bar^T g, not g: gravity's null-space part is left to the null-space "
           "spring, and the elbow sags until it balances. Controller 7 compensates g in joint space.",
           "Section 3.3.1; eqs. (52), (56), (58)", (
        Step("Holding still under 6 and 7", "The hand holds; what does the elbow do?", "the elbow plot", (6, 7), (
            Claim("under 6 the elbow sags more than 2x as far as under 7",
                  ratio(measure("elbow_drift", 6), measure("elbow_drift", 7)), ">", 2.0),
            Claim("while the hand holds its place (6)", measure("offset", 6, (3, 4)), "<", 1.0)),
             task="hold", duration=4.0,
             choices=first(("it sags under 6, not 7", "it sags under 7, not 6", "the same under both"),
                           (Claim("6 sags 2x 7's", ratio(measure("elbow_drift", 6), measure("elbow_drift", 7)),
                                  ">", 2.0),),
                           (Claim("7 sags 2x 6's", ratio(measure("elbow_drift", 7), measure("elbow_drift", 6)),
                                  ">", 2.0),))),)),
    Lesson("coupled_gains", "Controller 2 couples stiffness and damping", "Eq. (25): Kp multiplies e-dot too, so "
           "raising the task stiffness raises the damping with it and the step does not get faster; controller 4 "
           "has its own Kd (eq. (41)) and does.", "Section 3.1.2; eqs. (25), (41)", (
        Step("The step at the paper's gains", "Which is faster, 2 or 4?", "the hand error plot", (2, 4), (
            Claim("2 is still 20 mm off, on average, in the half second after the step",
                  measure("offset", 2, (0.5, 1.0)), ">", 20.0),
            Claim("and 4 more than 18 mm (e'' + Kd e' + Kp e = 0 at Kp 50, Kd 7.07 gives 20.1 mm)",
                  measure("offset", 4, (0.5, 1.0)), ">", 18.0)), task="step", duration=3.0,
             choices=first(("2", "4", "about the same"), (_faster(2, 4),), (_faster(4, 2),))),
        Step("Kp x4 on both", "Raise the stiffness four times: which gets faster?", "the hand error plot", (2, 4), (
            Claim("2 is still 20 mm off: the damping rose with Kp", measure("offset", 2, (0.5, 1.0)), ">", 20.0),
            Claim("4 is within 18 mm (its Kd = 2 sqrt(Kp) set apart; the closed form at Kp 200, Kd 28.28: 14.1 mm)",
                  measure("offset", 4, (0.5, 1.0)), "<", 18.0)),
             task="step", duration=3.0, gains={2: {"Kp": 40.0}, 4: {"Kp": 200.0, "Kd": 28.28}},
             choices=first(("2", "4", "about the same"), (_faster(2, 4),), (_faster(4, 2),))))),
    Lesson("orientation", "Orientation by quaternion feedback", "Section 4: the orientation error is eq. (72) of "
           "the desired and the actual unit quaternion, with no singularity; the cup stays level to hundredths of "
           "a degree. Controller 5's null-space torque leaks into it too (eq. (48)).", "Section 4; eq. (72)", (
        Step("The figure 8 with the cup", "How level does the cup stay: under which does it tilt most?",
             "the orientation plot and the cup",
             (4, 5, 6), (
                 Claim("4 and 6 hold the orientation within 0.05 deg",
                       worst("rms_orientation", (4, 6), (2, 10)), "<", 0.05),
                 Claim("5's orientation error is more than 10x theirs", ratio(
                     measure("rms_orientation", 5, (2, 10)), worst("rms_orientation", (4, 6), (2, 10))), ">", 10.0)),
             task="figure8_orient_slow", duration=10.0,
             choices=most(("4", "5", "6"), [measure("rms_orientation", c, (2, 10)) for c in (4, 5, 6)])),)),
    Lesson("model_error", "Model error hurts the controllers that need M", "Section 7: 4, 6 and 8 rely on an "
           "accurate inertia matrix; 2 and 5 forgive its errors. On the sarcos preset a 20 % error of the "
           "model's inertial parameters shows it; on the ideal plant (no sensing, no delay) the same error hurts "
           "5 most, which the paper's account does not predict.", "Sections 3, 7", (
        Step("The sarcos preset, the model as identified", "Which controllers track best?", "the leaderboard",
             (2, 4, 5, 6, 8), (
                 Claim("all alike: the worst within 1.6x of the best (seeds 0-4: 1.341-1.342)", ratio(
                     worst("rms_position", (2, 4, 5, 6, 8), (2, 10)), best("rms_position", (2, 4, 5, 6, 8), (2, 10))),
                     "<", 1.6),), preset="sarcos", duration=10.0,
             choices=first(("2 and 5", "4, 6 and 8", "all alike (within 1.5x)"), (apart((2, 5), (4, 6, 8), 1.5),),
                           (apart((4, 6, 8), (2, 5), 1.5),))),
        Step("Model error 0.2", "Now with 20 % error in the model's inertias: which track best?", "the leaderboard",
             (2, 4, 5, 6, 8), (
            Claim("4, 6 and 8 stray more than 1.8x as far as 2 and 5", ratio(
                best("rms_position", (4, 6, 8), (2, 10)), worst("rms_position", (2, 5), (2, 10))), ">", 1.8),),
             preset="sarcos", duration=10.0, knobs={"model_error": 0.2},
             choices=first(("2 and 5", "4, 6 and 8", "all alike (within 1.5x)"), (apart((2, 5), (4, 6, 8), 1.5),),
                           (apart((4, 6, 8), (2, 5), 1.5),))),
        Step("The same error on the ideal plant", "Without the robot's sensing and delay: which track best?",
             "the leaderboard",
             (4, 5, 6, 8), (
                 Claim("5 strays more than 1.5x as far as 4, 6 and 8", ratio(
                     measure("rms_position", 5, (2, 8)), worst("rms_position", (4, 6, 8), (2, 8))), ">", 1.5),),
             duration=8.0, knobs={"model_error": 0.2},
             choices=first(("5", "4, 6 and 8", "all alike (within 1.5x)"), (apart((5,), (4, 6, 8), 1.5, (2, 8)),),
                           (apart((4, 6, 8), (5,), 1.5, (2, 8)),))))),
)
BY_NAME = {lesson.name: lesson for lesson in LESSONS}


def get_lesson(name: str) -> Lesson:
    if name not in BY_NAME:
        raise ValueError(f"unknown lesson {name!r}; allowed: {', '.join(BY_NAME)}")
    return BY_NAME[name]
