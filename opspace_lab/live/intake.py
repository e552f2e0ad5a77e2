"""What a tick of the lab takes from its mailbox (commands.py): floods coalesced to their last value, and every
command that rebuilds the plant or ends a recording segment (`rebuilds`, `ends_segment`: a reset, a plant or
model change, recording on or off, a controller, gain-setting or task switch) held back so that they apply at
most once per REBUILD_INTERVAL, a burst kept as its last command per rebuild key. 200 controller switches in a
second are then at most three switches and three segments, and the physics keeps real time.

A command names its arm itself (commands.ArmCommand), so a held-back one needs nothing bound to it; what is applied
in one tick goes in the order it came, a recording toggle before the rebuilds of its batch.
"""

from __future__ import annotations

from .commands import REBUILD_INTERVAL, Command, SetRecording
from .mailbox import Mailbox


class Intake:
    """The mailbox (any thread posts) and what a tick takes from it (the simulation thread only)."""

    def __init__(self) -> None:
        self.mailbox = Mailbox()
        self.pending: dict[tuple, tuple[int, Command]] = {}  # rebuild key -> (arrival, its latest command),
        #                                                       waiting for REBUILD_INTERVAL
        self._last_rebuild = -1e9
        self._arrived = 0

    def post(self, cmd: Command) -> None:
        self.mailbox.post(cmd)

    def due(self, now: float) -> list[Command]:
        """The commands to apply now, in order."""
        cmds = self.mailbox.drain()
        last = {c.coalesce_key(): i for i, c in enumerate(cmds) if c.coalesce_key() is not None}
        due: list[tuple[float, Command]] = []
        for i, cmd in enumerate(cmds):
            key = cmd.coalesce_key()
            if key is not None and last[key] != i:
                continue
            self._arrived += 1
            if cmd.rebuilds or cmd.ends_segment:
                self.pending.pop(cmd.rebuild_key(), None)
                self.pending[cmd.rebuild_key()] = (self._arrived, cmd)
            else:
                due.append((self._arrived, cmd))
        if self.pending and now - self._last_rebuild >= REBUILD_INTERVAL:
            batch, self.pending = sorted(self.pending.values(), key=lambda p: p[0]), {}
            first = batch[0][0] - 0.5  # the batch's recording toggles go first (no segment opened to be closed)
            due += [(first if isinstance(c, SetRecording) else n, c) for n, c in batch]
            self._last_rebuild = now
        return [c for _, c in sorted(due, key=lambda p: p[0])]
