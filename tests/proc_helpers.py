"""What the process tests share: the processes below a pid, read from Linux's ``/proc``."""

from __future__ import annotations

import os
from pathlib import Path


def children() -> dict[int, list[int]]:
    """Every process's children, from each ``/proc/<pid>/stat``'s parent field."""
    out: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_bytes()
        except OSError:  # it ended while we read
            continue
        # the command name in parentheses may hold spaces: the parent is the 2nd field after the last ")"
        ppid = int(stat[stat.rfind(b")") + 2:].split()[1])
        out.setdefault(ppid, []).append(int(entry))
    return out


def descendants(pid: int) -> list[int]:
    """The pids of every process below ``pid`` (its children, theirs, ...), as they are now."""
    tree, seen, todo = children(), [], [pid]
    while todo:
        for child in tree.get(todo.pop(), []):
            seen.append(child)
            todo.append(child)
    return seen


def cmdline(pid: int) -> str:
    """``pid``'s command line, its arguments joined by spaces; "?" once it has ended."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return "?"
