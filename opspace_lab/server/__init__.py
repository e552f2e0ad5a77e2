"""server: the browser lab, viser over the headless lab (live/). Its parts:

    controls   the GUI's controls, one row each naming its command, and their validator
    door       what a browser reaches before viser: the handshake (Host, Origin), each connection's frames
    gate       the judge of each admitted message by the sender's role (instructor token, values, drags);
               instructor: each page's token field and Students connect; reach: addresses, URLs, QR code
    app        LabApp: the GUI and the scene thread; panel, plots: what it shows; pointer: clicks and drags
    launch     serve() and shutdown(); preflight: its checks
    scene, meshes, labels, layout, export   the arms in viser, static scenes; _viser_compat: viser's private API
    physics    the physics views drawn: ghost twins, inertia ellipsoids, 5's leak arrow (one batched node each)
May import: everything below it (model, control, plant, record, run, studies, identify, live), viser (and its
websockets and msgspec), segno and psutil (the QR code, the interfaces). Only lessons (their static scenes), cli
and perf import it.
"""

from .app import LabApp
from .launch import serve, shutdown

__all__ = ["LabApp", "serve", "shutdown"]
