"""server: the browser lab (viser). `serve()` and its parts: lab (the LiveLab simulation thread, the one owner
of the live run, fed only through mailbox), controls (the GUI's controls, declared, and their validator), gate
(the door every browser message passes: origin, instructor token, values, drags), app (the LabApp GUI and serve),
scene and meshes (the arm in viser), export (static scenes).
May import: everything below it (model, control, plant, record, run, studies, identify) and viser. Only cli and
perf import it.
"""

from .app import LabApp, serve, shutdown
from .lab import LiveLab

__all__ = ["LabApp", "LiveLab", "serve", "shutdown"]
