"""Laws that misbehave after T [s] of sim time (BAD_LAW_AFTER in the environment), each in its own way: a guest
must contain every one of them (control.guest; tests/test_guest.py, `python -m opspace_lab.perf guests`). Before T
each holds the arm with a joint PD about q_rest plus C + g. A law file, loaded by its guest only: never imported."""

import os
import signal
import sys
import time

import numpy as np

T = float(os.environ.get("BAD_LAW_AFTER", "0.05"))  # [s] of sim time before the law misbehaves


class Good:
    """A joint PD about q_rest, with the model's C + g."""

    def command(self, s):
        return s.h - 5.0 * s.qd + 20.0 * (s.gains.q_rest - s.q)


class Sleeps(Good):
    def command(self, s):
        if s.t > T:
            time.sleep(0.02)  # within a step's bounds (its deadline, WALL of them asleep), not real time
        return super().command(s)


class Blocks(Good):
    def command(self, s):
        if s.t > T:
            time.sleep(1.0)  # as if waiting on a socket or input()
        return super().command(s)


class Loops(Good):
    def command(self, s):
        while s.t > T:
            pass
        return super().command(s)


class Exits(Good):
    def command(self, s):
        if s.t > T:
            sys.exit(3)
        return super().command(s)


class Interrupts(Good):
    def command(self, s):
        if s.t > T:
            raise KeyboardInterrupt
        return super().command(s)


class Quits(Good):
    def command(self, s):
        if s.t > T:
            os._exit(7)
        return super().command(s)


class Crashes(Good):
    def command(self, s):
        if s.t > T:
            os.kill(os.getpid(), signal.SIGSEGV)
        return super().command(s)


class Allocates(Good):
    def __init__(self):
        self.kept = []

    def command(self, s):
        if s.t > T:
            self.kept.append(np.empty(300_000_000 // 8))  # 300 MB a call, kept: past the guest's 1 GiB at once
        return super().command(s)


class Nan(Good):
    def command(self, s):
        tau = super().command(s)
        return tau * np.nan if s.t > T else tau


class Slow(Good):
    def command(self, s):
        if s.t > T:
            t0 = time.thread_time()
            while time.thread_time() - t0 < 0.002:  # 2 ms of CPU a step: within the deadline, not real time
                pass
        return super().command(s)
