"""What Linux's /proc says of processes: CPU ticks, the process tree, resident memory, threads; and the one
write, a scheduler autogroup's nice value. A process gone in the meantime counts nothing."""

from __future__ import annotations

import os


def _stat_fields(pid) -> list[str]:
    """The fields of /proc/PID/stat after the command name (which may hold spaces and parentheses): field 3 of
    proc(5), the state, is index 0."""
    with open(f"/proc/{pid}/stat") as f:
        return f.read().rsplit(")", 1)[1].split()


def cpu_ticks(pids) -> int:
    """user + system clock ticks of these processes (those gone count nothing)."""
    total = 0
    for pid in pids:
        try:
            fields = _stat_fields(pid)
            total += int(fields[11]) + int(fields[12])
        except (OSError, IndexError, ValueError):
            pass
    return total


def descendants(root: int) -> list[int]:
    """root and every process below it (Chromium's zygote starts sessions of its own: not one process group)."""
    parent = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                parent[int(entry)] = int(_stat_fields(entry)[1])
            except (OSError, IndexError, ValueError):
                pass
    found, frontier = [root], [root]
    while frontier:
        frontier = [pid for pid, ppid in parent.items() if ppid in frontier]
        found.extend(frontier)
    return found


def lower(pids) -> None:
    """Nice 19 for these processes' scheduler autogroups too: with autogroups on (Linux's default for desktop
    sessions), nice counts only inside a session, and Chromium starts a session of its own, which would otherwise
    share the cores half and half with the lab's."""
    for pid in pids:
        try:
            with open(f"/proc/{pid}/autogroup", "w") as f:
                f.write("19")
        except OSError:
            pass


def rss_mb() -> float:
    """This process's resident memory [MB] (nan where /proc does not say)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def threads() -> int:
    """This process's threads."""
    return len(os.listdir("/proc/self/task"))
