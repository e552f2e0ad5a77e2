"""live: the headless lab. One `Lab` of N >= 1 arms on one sim clock, in real time in the one thread that owns
them, fed only through its mailbox of typed commands; no GUI (server/ draws it in viser, lessons/ and the
examples step it in sim time).

    commands   typed commands (one frozen dataclass each): what each acts on (the lab, one arm by its index, or
               every arm), how a flood of it coalesces, whether it rebuilds the plant; the only way in
    lab        Lab: the arms on one clock, the dispatcher, the simulation thread, LabStatus
    arm        Arm: one plant and controller, its ring log, per-arm commands, the divergence policy, ArmStatus
    intake     what a tick takes from the mailbox (floods coalesced, rebuilds and switches rate limited); mailbox
    laws       the laws the operator loaded (serve --law), by tag; parse_controllers
    session    the recordings: Session (folder, segments, index.json, disk budget) and one ArmRecording per arm
    scoring    the live leaderboard (RMS over each whole task cycle) and the plots' history
    pacing     Pacing: the real-time factor, the 3D view's rate, the clock's speed, the status line
    drags      a drag on one arm and its mirrors; published: the latest snapshot behind a lock
    physics    the page's physics views (Shown, the per-arm Observer); twin: each arm's unpushed ghost twin
May import: model, control, plant, record, run, studies. Never viser, server, lessons or cli
(tests/test_layout.py: importing it loads no viser).
"""

from .commands import Command
from .lab import Lab, LabSnapshot

__all__ = ["Command", "Lab", "LabSnapshot"]
