"""server: the browser lab (viser). One `Lab` of N >= 1 arms and its parts:

    commands   typed commands (one frozen dataclass each: scope, coalescing, rebuild), the GUI's only way in
    lab        Lab: the arms on one clock, the mailbox, the dispatcher, the simulation thread
    arm        Arm: one plant and controller, its ring log, per-arm commands, the divergence policy, its snapshot
    session    the recordings: Session (folder, segments, index.json, disk budget) and one ArmRecording per arm
    scoring    the live leaderboard (RMS over each whole task cycle) and the plots' history
    pacing     Pacing: the real-time factor, the 3D view's rate, the clock's speed, the status line
    controls   the GUI's controls, one row each naming its command, and their validator
    door       what a browser reaches before viser: the handshake (Host, Origin), each connection's frames
    gate       the judge of each admitted message by the sender's role (instructor token, values, drags);
               instructor: each page's token field and Students connect; reach: addresses, URLs, QR code
    intake     what a tick takes from the mailbox (floods coalesced, rebuilds and switches rate limited)
    app        LabApp: the GUI and the scene thread; launch: serve() and shutdown(), preflight: its checks
    scene, meshes, export   the arms in viser, static scenes; _viser_compat: viser's private API, in one place
May import: everything below it (model, control, plant, record, run, studies, identify), viser (and its websockets
and msgspec), segno and psutil (the QR code, the interfaces). Only cli and
perf import it.
"""

from .app import LabApp
from .lab import Lab
from .launch import serve, shutdown

__all__ = ["Lab", "LabApp", "serve", "shutdown"]
