"""A student's law runs as a guest: in a child process of its own (guest_child.py), stepped in lockstep with the
simulation through a shared block of memory and a pair of pipes, with a deadline per control step. Whatever the
law does (sleeps, loops, exits, raises SystemExit, allocates without end, crashes the interpreter), the lab waits
for it at most its deadline and goes on; what happened is a LawError naming the law, the step and the cause.

    Guest        one child process: load (with a time limit), then command(s) once per control step
    law_info     what the law's class declares (gains_from, null_space, its docstring line, the file's sha256),
                 read by a guest, never by importing the file into the lab's own process
    lease        a guest for a law: a spare one already loaded where the lab keeps one warm (keep_warm: the live
                 lab, so that a switch to a law never waits for a process to start), else a new one
    LIMITS       the deadline per step, the time to load, the guest's address space and CPU seconds: set once by
                 the command line (--law-deadline), read by every guest started after

A guest is killed when its controller is dropped (weakref.finalize), at a failure (a late answer may never be
trusted), and at exit (close_all: the server's shutdown). The round trip's cost per control step is measured by
`opspace-lab bench --perf --law FILE.py:Class` (studies.costs) beside the step.
"""

from __future__ import annotations

import atexit
import json
import mmap
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import weakref
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .catalog import CONTROLLERS
from .guest_child import GAINS, STATE, offsets
from .law_spec import LawError, LawSpec

CHILD = Path(__file__).resolve().with_name("guest_child.py")
SHM_DIR = "/dev/shm" if os.path.isdir("/dev/shm") else None  # the shared block: a file in memory where there is one
ASLEEP = 0.25  # [s] a guest that sleeps or blocks in one step (beyond its deadline) is waited for this long at most
MAX_WAIT = 2.0  # [s] of wall time a guest is waited for at most, whatever the machine does
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")  # /proc/stat's unit of time [1/s]
STEAL_EVERY = 100  # control steps between two readings of the host's stolen time (a step's baseline: generous)


@dataclass(frozen=True)
class Limits:
    deadline: float = 0.25  # [s] of the guest's own CPU time for a control step's answer (ASLEEP for a law that
    #                         sleeps); a good numpy law takes 0.05-0.2 ms (bench --perf): the rest is room for a busy
    #                         machine, whose kernel's stalls (a page fault under memory pressure, a virtual
    #                         machine's host) the guest's clock counts as its own: 50 ms failed a good law in CI
    load_timeout: float = 30.0  # [s] the guest's start: Python, numpy, the law's import, its class built
    memory: float = float(1 << 30)  # [bytes] the guest's address space (RLIMIT_AS): MemoryError past it
    cpu_seconds: float = 3600.0  # [s] of CPU the guest may use in all (RLIMIT_CPU): about 9 h of a 0.1 ms law


ENV = "OPSPACE_LAB_LAW_DEADLINE"  # [s] the deadline, as set_limits left it: a batch run's worker processes read it
ENV_LOAD = "OPSPACE_LAB_LAW_LOAD_TIMEOUT"  # [s] the load's time limit, where the environment sets one


def _checked(name: str, value: object) -> float:
    if name not in Limits.__dataclass_fields__:
        raise ValueError(f"unknown guest limit {name!r}; allowed: {', '.join(Limits.__dataclass_fields__)}")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < float("inf"):
        raise ValueError(f"guest limit {name} = {value!r}: a positive finite number is needed")
    return float(value)


LIMITS = [Limits(**{name: _checked(name, float(os.environ[var])) for name, var in (("deadline", ENV),
                                                                                   ("load_timeout", ENV_LOAD))
                    if os.environ.get(var)})]


def set_limits(**changes: float) -> Limits:
    """Change the guests' limits (the command line's --law-deadline, in ms there) for this process and the worker
    processes it starts; ValueError naming a bad one."""
    for name, value in changes.items():
        _checked(name, value)
    LIMITS[0] = replace(LIMITS[0], **changes)
    os.environ[ENV] = repr(LIMITS[0].deadline)
    return LIMITS[0]


class GuestFailure(LawError):
    """The guest did not answer within its deadline, exited, was killed, or raised a BaseException that is not an
    Exception (SystemExit, KeyboardInterrupt): the law's arm cannot go on with it (the live lab runs controller 5
    there; a batch run stops)."""


@dataclass(frozen=True)
class LawInfo:
    """What a law's class declares, as its guest read it."""

    gains_from: int
    null_space: str | None
    label: str  # its docstring's first line (its class name without one)
    sha256: str  # of the file: which version ran
    has_reset: bool


class Guest:
    """One child process running one instance of a law. `ready()` waits for its load; `command(s, fresh)` hands it
    one state and returns its torque (the shared block's copy), or raises LawError / GuestFailure."""

    def __init__(self, spec: LawSpec, n: int, limits: Limits | None = None):
        self.spec, self.n, self.limits = spec, n, limits or LIMITS[0]
        self.at = offsets(n)
        size = self.at["_total"].stop
        self.workdir = tempfile.mkdtemp(prefix="opspace-lab-guest-")
        fd, self.block_path = tempfile.mkstemp(prefix="opspace-lab-guest-", dir=SHM_DIR)
        os.ftruncate(fd, 8 * size)
        self._map = mmap.mmap(fd, 8 * size)
        os.close(fd)
        self.block = np.ndarray((size,), dtype=np.float64, buffer=self._map)
        self.block[:] = 0.0
        self.block[self.at["started"]] = -1.0  # no step begun
        call_r, self._call = os.pipe()
        self._answer, answer_w = os.pipe()
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        allowed = ",".join(str(c) for c in CONTROLLERS)
        self.proc = subprocess.Popen(
            [sys.executable, str(CHILD), self.block_path, str(n), str(call_r), str(answer_w), spec.path,
             spec.class_name, str(int(self.limits.memory)), str(int(self.limits.cpu_seconds)), allowed],
            pass_fds=(call_r, answer_w), cwd=self.workdir, env=env, stdin=subprocess.DEVNULL,
            start_new_session=True)  # its own process group: a terminal's Ctrl-C is the lab's, not the law's
        os.close(call_r)
        os.close(answer_w)
        self._poll = select.poll()
        self._poll.register(self._answer, select.POLLIN)
        self._seq = -1
        self._steal_base = _steal()  # [s] the host's stolen time, read every STEAL_EVERY steps
        self.info: LawInfo | None = None
        self.failed: LawError | None = None
        self.elapsed = 0.0  # [s] the last step's round trip (wall time)
        self.cpu = 0.0  # [s] the guest's own CPU time for the last step (its thread's clock)
        self.own = 0.0  # [s] the last step's time in the guest less its waits for a CPU (computing or asleep)
        task = f"/proc/{self.proc.pid}/task/{self.proc.pid}"
        self._stat, self._schedstat = f"{task}/stat", f"{task}/schedstat"
        self._finalize = weakref.finalize(self, _release, os.getpid(), self.proc, (self._call, self._answer),
                                          (self.block_path, self.workdir))
        _ALL.add(self)

    # -- reading the answer pipe ----------------------------------------------------------------------------------
    def _read(self, timeout: float) -> bytes | None:
        """One byte of the answer pipe within `timeout` [s] (b"" at its end: the guest exited), None: none yet."""
        if not self._poll.poll(max(0, int(np.ceil(timeout * 1000)))):
            return None
        return os.read(self._answer, 1)

    def _line(self, timeout: float = 2.0) -> dict[str, object]:
        """The JSON line that follows an 'h' or 'e' answer."""
        data, end = b"", time.monotonic() + timeout
        while not data.endswith(b"\n"):
            chunk = self._read(end - time.monotonic())
            if not chunk:
                raise self._fail("wrote half an answer and stopped" if chunk is None else self._exit_text())
            data += chunk
        return json.loads(data)

    def _exit_text(self) -> str:
        try:
            code = self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            return "closed its pipe"
        if code < 0:
            name = signal.Signals(-code).name
            why = {"SIGXCPU": f": its {self.limits.cpu_seconds} s of CPU are used up", "SIGKILL": ": killed",
                   "SIGSEGV": ": a crash in native code"}.get(name, "")
            return f"was stopped by {name}{why}"
        return f"exited with status {code}"

    def _fail(self, text: str) -> GuestFailure:
        failed = GuestFailure(f"{self.spec.class_name} {text}")
        self.failed = failed
        self.close()
        return failed

    # -- the law's life -------------------------------------------------------------------------------------------
    def ready(self) -> LawInfo:
        """Wait for the guest's load (at most the load timeout): the class's declarations, or LawError naming what
        stopped it (an import error, an exit or a hang at import, a wrong class)."""
        if self.info is not None:
            return self.info
        if self.failed is not None:
            raise self.failed
        t_load = self.limits.load_timeout
        code = self._read(t_load)
        if code is None:
            raise self._fail(f"did not load within {t_load:g} s ({self.spec}: a loop or a wait at import?)")
        if code == b"":
            raise self._fail(f"({self.spec}) {self._exit_text()} while loading")
        message = self._line()
        if code != b"h":
            self.close()
            self.failed = LawError(str(message["what"]))
            raise self.failed
        claim = message["null_space"]
        self.info = LawInfo(gains_from=int(str(message["gains_from"])),
                            null_space=None if claim is None else str(claim), label=str(message["label"]),
                            sha256=str(message["sha256"]), has_reset=bool(message["has_reset"]))
        return self.info

    def _thread(self) -> tuple[float, str]:
        """The guest's main thread now: [s] on a CPU so far (schedstat: the kernel updates it at least every
        scheduler tick), and its state: "R" computing or waiting for a CPU, "S" / "D" asleep or blocked ("" once it
        is gone)."""
        try:
            with open(self._stat) as f:
                state = f.read().rpartition(")")[2].split()[0]
            with open(self._schedstat) as f:
                return int(f.read().split()[0]) * 1e-9, state
        except (OSError, ValueError, IndexError):
            return 0.0, ""

    def command(self, s, fresh: bool, where: str) -> np.ndarray:
        """The law's torque for state `s` (a LawState): its reset first where `fresh`. The lab waits until the
        guest has computed for the deadline (its own CPU time), or has slept or blocked for ASLEEP
        more: the time the machine kept it waiting for a CPU (a busy machine, not the law) does not count, up to
        MAX_WAIT of wall time."""
        if self.failed is not None:
            raise self.failed
        self.ready()
        block, at = self.block, self.at
        for name, _ in STATE:
            v = getattr(s, name)
            block[at[name]] = 0.0 if v is None else np.ravel(v)
        for name, _ in GAINS:
            block[at[name]] = getattr(s.gains, name)
        self._seq += 1
        if self._seq % STEAL_EVERY == 0:  # the host's stolen time before this step: a baseline (_late)
            self._steal_base = _steal()
        t0 = time.perf_counter()
        try:
            os.write(self._call, b"r" if fresh else b"c")
        except OSError:  # its end of the pipe is gone: the guest ended between two steps
            raise self._fail(f"{self._exit_text()} before {where}") from None
        deadline = self.limits.deadline
        code = self._read(deadline)
        if code is None:
            code = self._late(t0, where)
        self.elapsed = time.perf_counter() - t0
        if code == b"o":
            self.cpu = float(block[at["cpu_end"]][0] - block[at["cpu_start"]][0])
            self.own = float(block[at["own"]][0])
            return block[at["tau"]].copy()
        if code == b"":
            raise self._fail(f"{self._exit_text()} {where}")
        message = self._line()
        text = f"{self.spec.class_name}.{message['what']} {where}"
        if message.get("kind") == "torque":  # as law_state.checked_torque says it
            text += f": a torque is {self.n} numbers [N m], one per joint" + (
                f" (shape ({self.n},))" if message.get("shape") else "")
        if message.get("kind") == "exit":
            failed = GuestFailure(text)
            self.failed = failed
            self.close()
            raise failed
        raise LawError(text)

    def _late(self, t0: float, where: str) -> bytes:
        """Past the deadline of wall time: wait on while the guest has neither computed for the deadline (its CPU
        time) nor slept or blocked for ASLEEP since (sampled each millisecond: its time waiting for a
        CPU is the machine's, not the law's); then it failed."""
        deadline, at = self.limits.deadline, self.at
        slept, last, steal0 = 0.0, time.perf_counter(), self._steal_base
        while True:
            code = self._read(0.001)
            if code is not None:
                return code
            now = time.perf_counter()
            cpu, state = self._thread()
            if state in ("S", "D"):
                slept += now - last
            last = now
            started = self.block[at["started"]][0] == self._seq
            used = max(0.0, cpu - float(self.block[at["cpu_start"]][0])) if started else 0.0
            if used >= deadline:  # less what a virtual machine's host took meanwhile (counted as the guest's)
                used -= _steal() - steal0
            if used >= deadline:
                raise self._fail(f"did not answer within {deadline * 1e3:g} ms of its own CPU time {where}")
            if slept >= ASLEEP:
                raise self._fail(f"did not answer {where}: it slept or waited {1e3 * (now - t0):.0f} ms (computed "
                                 f"{1e3 * used:.1f} ms)")
            if now - t0 >= MAX_WAIT:
                raise self._fail(f"did not answer within {MAX_WAIT:g} s {where} (the machine gave it "
                                 f"{1e3 * used:.1f} ms of CPU)")

    @property
    def alive(self) -> bool:
        return self.failed is None and self.proc.poll() is None

    def close(self) -> None:
        """Kill the guest and free its block, pipes and folder (at once; idempotent)."""
        _ALL.discard(self)
        self._finalize()


def _steal() -> float:
    """[s] the time this (virtual) machine's host took its CPUs away, all CPUs together (/proc/stat; 0 if none)."""
    try:
        with open("/proc/stat") as f:
            return int(f.readline().split()[8]) / CLOCK_TICKS
    except (OSError, ValueError, IndexError):
        return 0.0


def _release(owner: int, proc: subprocess.Popen, fds: tuple[int, int], paths: tuple[str, str]) -> None:
    if os.getpid() != owner:  # a forked copy of the lab's process: the guest is its parent's
        return
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the law's own children with it
        except ProcessLookupError:
            pass
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        pass
    for fd in fds:
        try:
            os.close(fd)
        except OSError:
            pass
    block, workdir = paths
    try:
        os.unlink(block)  # its memory goes with the last map of it (the guest's own block object, if alive)
    except FileNotFoundError:
        pass
    shutil.rmtree(workdir, ignore_errors=True)


_ALL: weakref.WeakSet[Guest] = weakref.WeakSet()  # every guest alive, for close_all
_SPARES: dict[tuple[str, str, int], Guest] = {}  # a law kept warm -> its spare guest, loading or loaded
_WARM: set[tuple[str, str, int]] = set()
_INFO: dict[tuple[str, str], LawInfo] = {}
_LOCK = threading.Lock()


def _start_spare(key: tuple[str, str, int], spec: LawSpec, n: int) -> None:
    guest = Guest(spec, n)
    with _LOCK:
        if key in _SPARES or key not in _WARM:
            guest.close()
        else:
            _SPARES[key] = guest


def lease(spec: LawSpec, n: int) -> Guest:
    """A guest for `spec` on an arm of n joints: the spare where there is one (and another spare started in the
    background, for a law kept warm), else a new one."""
    key = (spec.path, spec.class_name, n)
    with _LOCK:
        guest = _SPARES.pop(key, None)
    if guest is None or guest.failed is not None or guest.proc.poll() is not None:
        guest = Guest(spec, n)
    if key in _WARM:
        threading.Thread(target=_start_spare, args=(key, spec, n), name="opspace-lab-guest-spare",
                         daemon=True).start()
    return guest


def keep_warm(spec: LawSpec, n: int) -> None:
    """Keep one loaded guest of `spec` ready (the live lab: a switch to the law, a reset, a gain change take it
    without waiting for a process to start)."""
    key = (spec.path, spec.class_name, n)
    with _LOCK:
        _WARM.add(key)
        have = key in _SPARES
    if not have:
        _start_spare(key, spec, n)


def law_info(spec: LawSpec, n: int = 7) -> LawInfo:
    """The law's declarations, loaded once per process by a guest (kept as the spare of a law kept warm); LawError
    naming what failed."""
    key = (spec.path, spec.class_name)
    if key not in _INFO:
        guest = lease(spec, n)
        _INFO[key] = guest.ready()
        with _LOCK:
            kept = (*key, n) not in _SPARES  # unused: the next lease takes it
            if kept:
                _SPARES[(*key, n)] = guest
        if not kept:
            guest.close()
    return _INFO[key]


def close_all() -> None:
    """Kill every guest of this process (the server's shutdown; atexit)."""
    with _LOCK:
        _WARM.clear()
        _SPARES.clear()
    for guest in list(_ALL):
        guest.close()


atexit.register(close_all)
