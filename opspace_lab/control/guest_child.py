"""The guest's side: a student's law in a process of its own (control/guest.py starts it as a script, by path).

It imports only the standard library and numpy, so that it starts in a fraction of a second and the law sees none
of the lab: no pinocchio, no MuJoCo, no simulation state. In order:
    1. resource limits on itself (address space, CPU seconds), before any of the law's code runs;
    2. the law's file imported as a module of its own and its class checked against the contract
       (docs/own-controller.md), then built without arguments; the result ("hello": the class's gains_from,
       null_space, docstring line, the file's sha256) or the error, as one line of JSON on the answer pipe;
    3. then, per control step: wait for one byte on the call pipe ('c' command, 'r' reset then command), read the
       state `s` from the shared block (LAYOUT: the same table as the parent's), call the law, write its torque,
       answer 'o' (or 'e' and a JSON line with what it raised). Anything the law raises, BaseException included
       (SystemExit, KeyboardInterrupt), is a failure of the law, reported, never a traceback; after a BaseException
       that is not an Exception the guest ends.

Usage (control.guest.Guest builds it): python guest_child.py BLOCK N CALL_FD ANSWER_FD FILE CLASS MEMORY CPU GAINS
(BLOCK: the shared block's file, mapped by both; GAINS: the numbers gains_from may take)
"""

from __future__ import annotations

import gc
import hashlib
import importlib.util
import json
import os
import resource
import sys
import time
import traceback
from types import SimpleNamespace
from typing import Any

STATE = (("t", 1), ("dt", 1), ("m", 1), ("q", "n"), ("qd", "n"), ("x", 3), ("xd", 3), ("quat", 4), ("omega", 3),
         ("x_d", 3), ("xd_d", 3), ("xdd_d", 3), ("quat_d", 4), ("omega_d", 3), ("omegadot_d", 3), ("e_o", 3),
         ("J", "6n"), ("Jdot_qd", 6), ("M", "nn"), ("h", "n"), ("g", "n"), ("null_cost_grad", "n"))
GAINS = (("Kp", 3), ("Kd", 3), ("Ko", 3), ("Ka", 3), ("alpha", 1), ("Kqp", "n"), ("Kqd", "n"), ("Kw", "n"),
         ("q_rest", "n"), ("KN", "n"))
# The shared block, float64 throughout: the step the guest has begun and its thread's CPU clock then and at its
# answer [s] (the parent tells a guest the machine held back from one that computes), the step's own time [s]
# (its wall time less its waits for a CPU: what the law took, computing or asleep), the state, the gains, the
# torque it answers.
LAYOUT = (("started", 1), ("cpu_start", 1), ("cpu_end", 1), ("own", 1), *STATE, *GAINS, ("tau", "n"))
SHAPES = {"J": (6, "n"), "M": ("n", "n")}


def offsets(n: int) -> dict[str, slice]:
    """LAYOUT for n joints: name -> its slice of the block (float64 entries)."""
    size = {1: 1, 3: 3, 4: 4, 6: 6, "n": n, "6n": 6 * n, "nn": n * n}
    out, at = {}, 0
    for name, k in LAYOUT:
        out[name] = slice(at, at + size[k])
        at += size[k]
    out["_total"] = slice(0, at)
    return out


def orphan_watch(period: float = 0.5) -> None:
    """End the guest when the lab's process is gone (its parent changes), even while the law loops."""
    import threading

    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(period)
        os._exit(5)

    threading.Thread(target=watch, name="orphan-watch", daemon=True).start()


def cpu_waits(schedstat: str) -> float:
    """[s] this thread's time waiting for a CPU so far (runnable, not running: the machine's delay), 0 unknown."""
    try:
        with open(schedstat) as f:
            return int(f.read().split()[1]) * 1e-9
    except (OSError, ValueError, IndexError):
        return 0.0


def limit(memory: int, cpu: int) -> None:
    """The guest's own ceilings: its address space [bytes] and its CPU time [s] (SIGXCPU, then SIGKILL, past it)."""
    if memory > 0:
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    if cpu > 0:
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 5))


def failure(err: BaseException, path: str) -> str:
    """`Type: message`, and the law file's deepest line in the traceback ("(mine.py, line 14: return 1 / 0)")."""
    text = f"{type(err).__name__}: {err}" if str(err) else type(err).__name__
    frames = [f for f in traceback.extract_tb(err.__traceback__) if f.filename == path]
    if frames:
        f = frames[-1]
        text += f" ({os.path.basename(path)}, line {f.lineno}" + (f": {f.line.strip()})" if f.line else ")")
    return text


def load(path: str, class_name: str, allowed_gains: list[int]) -> tuple[Any, dict[str, object]]:
    """The law's class from its file, checked, and one instance of it: (instance, hello). Raises LoadError."""
    with open(path, "rb") as f:
        source = f.read()
    digest = hashlib.sha256(source).hexdigest()
    name = f"opspace_lab_law_{digest[:16]}"
    where = importlib.util.spec_from_file_location(name, path)
    if where is None or where.loader is None:
        raise LoadError(f"{os.path.basename(path)} cannot be imported as a Python module")
    module = importlib.util.module_from_spec(where)
    sys.modules[name] = module
    try:
        where.loader.exec_module(module)
    except SyntaxError as err:
        raise LoadError(f"{os.path.basename(path)}, line {err.lineno}: SyntaxError: {err.msg}") from None
    except BaseException as err:  # noqa: B036 (a law's exit or interrupt at import is its failure, named)
        raise LoadError(f"{os.path.basename(path)}: importing it raised {failure(err, path)}") from None
    cls = getattr(module, class_name, None)
    spec = f"{os.path.basename(path)}:{class_name}"
    if not isinstance(cls, type):
        found = sorted(n for n, v in vars(module).items() if isinstance(v, type) and v.__module__ == name)
        raise LoadError(f"{os.path.basename(path)} has no class {class_name!r}; classes in it: "
                        f"{', '.join(found) or 'none'}")
    if not callable(getattr(cls, "command", None)):
        raise LoadError(f"{spec}: the class has no method command(self, s) returning the joint torques")
    reset = getattr(cls, "reset", None)
    if reset is not None and not callable(reset):
        raise LoadError(f"{spec}: reset must be a method reset(self, s)")
    g = getattr(cls, "gains_from", 5)
    if isinstance(g, bool) or g not in allowed_gains:
        raise LoadError(f"{spec}: gains_from = {g!r}; allowed: the number of a built-in controller, "
                        f"{', '.join(map(str, allowed_gains))}")
    claim = getattr(cls, "null_space", None)
    if claim not in (None, "projected", "consistent"):
        raise LoadError(f"{spec}: null_space = {claim!r}; allowed: None, 'projected' (eq. (46)'s (I - J^+ J) "
                        "projection) or 'consistent' (dynamically consistent, eqs. (55), (60), (64))")
    try:
        law = cls()
    except BaseException as err:  # noqa: B036
        raise LoadError(f"{spec}: {class_name}() raised {failure(err, path)}; a law is built without "
                        "arguments") from None
    doc = (cls.__doc__ or "").strip()
    hello = {"gains_from": g, "null_space": claim, "label": doc.splitlines()[0].strip() if doc else class_name,
             "sha256": digest, "has_reset": reset is not None}
    return law, hello


class LoadError(Exception):
    pass


def state(block, at: dict[str, slice], n: int) -> SimpleNamespace:
    """The law's `s` from the shared block: every array the law's own (a copy), as control.law_state.LawState."""
    s = SimpleNamespace()
    for name, _ in STATE:
        v = block[at[name]]
        setattr(s, name, float(v[0]) if len(v) == 1 else v.copy())
    s.m, s.n = int(s.m), n
    s.J, s.M = s.J.reshape(6, n), s.M.reshape(n, n)
    if s.m != 6:
        s.quat_d = s.omega_d = s.omegadot_d = None
    gains = {name: block[at[name]].copy() for name, _ in GAINS}
    gains["alpha"] = float(gains["alpha"][0])
    s.gains = SimpleNamespace(**gains)
    return s


def answer(fd: int, code: bytes, message: dict[str, object] | None = None) -> None:
    os.write(fd, code + (json.dumps(message).encode() + b"\n" if message is not None else b""))


def main(argv: list[str]) -> int:
    block_path, n_text, call_text, answer_text, path, class_name, memory, cpu, allowed = argv
    n, call_fd, answer_fd = int(n_text), int(call_text), int(answer_text)
    limit(int(memory), int(cpu))
    orphan_watch()
    import mmap

    import numpy as np

    at = offsets(n)
    fd = os.open(block_path, os.O_RDWR)
    block = np.ndarray((at["_total"].stop,), dtype=np.float64, buffer=mmap.mmap(fd, 8 * at["_total"].stop))
    os.close(fd)
    try:
        law, hello = load(path, class_name, [int(x) for x in allowed.split(",")])
    except LoadError as err:
        answer(answer_fd, b"e", {"what": str(err)})
        return 2
    except BaseException as err:  # noqa: B036 (reading the file, or anything else the load met)
        answer(answer_fd, b"e", {"what": f"{class_name}: loading it raised {failure(err, path)}"})
        return 2
    gc.freeze()  # what the load made (numpy, the law's module) is never scanned again: a full collection of it took
    #              6.5 ms here, 20 ms and more on a busy machine, and would land on one control step's deadline
    answer(answer_fd, b"h", hello)
    reset = getattr(law, "reset", None)
    schedstat = f"/proc/self/task/{os.getpid()}/schedstat"  # the main thread's (its id is the process's)
    step = 0
    while True:
        op = os.read(call_fd, 1)
        if op in (b"", b"q"):
            return 0
        block[at["cpu_start"]] = time.thread_time()
        block[at["started"]] = step
        t0, waited0 = time.perf_counter(), cpu_waits(schedstat)
        what = "reset" if op == b"r" and reset is not None else "command"
        try:
            s = state(block, at, n)
            if what == "reset" and reset is not None:
                reset(s)
                what = "command"
            out = law.command(s)
        except Exception as err:
            answer(answer_fd, b"e", {"what": f"{what} raised {failure(err, path)}", "kind": "raised"})
        except BaseException as err:  # noqa: B036 (SystemExit, KeyboardInterrupt: the law's, reported, then the end)
            answer(answer_fd, b"e", {"what": f"{what} raised {failure(err, path)}", "kind": "exit"})
            return 3
        else:
            try:
                tau = np.asarray(out, dtype=float)
            except (TypeError, ValueError):
                tau = None
            if tau is None or tau.shape != (n,):
                shown = f"shape {tau.shape}" if tau is not None else f"{type(out).__name__} {str(out)[:60]!r}"
                answer(answer_fd, b"e", {"what": f"command returned {shown}", "kind": "torque",
                                         "shape": tau is not None})
            else:
                block[at["tau"]] = tau
                block[at["cpu_end"]] = time.thread_time()
                block[at["own"]] = time.perf_counter() - t0 - (cpu_waits(schedstat) - waited0)
                answer(answer_fd, b"o")
        step += 1


if __name__ == "__main__":
    try:
        code = main(sys.argv[1:])
    except BaseException:  # noqa: B036 (the guest's own failure: said on stderr, never a hang)
        traceback.print_exc()
        code = 4
    os._exit(code)  # no interpreter teardown: a law's atexit or thread cannot keep the guest alive
