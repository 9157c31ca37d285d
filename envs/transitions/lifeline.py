"""Worker processes end with the run that started them, whatever ended the run (SIGKILL included).

A run that measures with ``workers >= 2`` starts, besides the measurement workers, the
multiprocessing forkserver (the workers' parent) and the resource tracker. None of them notices on
its own when the run dies by a signal it cannot catch: the workers hold the forkserver's "alive"
pipe and the queues' write ends open, so nothing reaches EOF, and they would keep running,
reparented to init. This module ties them to the run:

- **a worker** (:func:`arm_worker`, called by the pool's initializer with the run's PID) asks the
  kernel for ``SIGKILL`` when its parent dies (``prctl(PR_SET_PDEATHSIG)``, Linux) where that parent
  is the forkserver, and runs a watchdog thread that ends the worker once the run's PID is gone,
  whatever the start method (with ``spawn`` the parent is the run itself);
- **the forkserver** imports :mod:`envs.transitions._forkserver_lifeline` first among its preloaded
  modules, which calls :func:`arm_forkserver`: a watchdog that ends the forkserver once its parent
  (the run) is gone; its workers' parent-death signal then fires too;
- **the resource tracker** needs nothing: it exits when every process holding its pipe (the run
  and the workers) has ended.

The watchdogs are daemon threads that wake every :data:`POLL_SECONDS`, read one ``/proc`` file or
make one system call, and end the process silently with ``os._exit``: a run's processes are gone
about a second after it is.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

__all__ = ["POLL_SECONDS", "process_start_time", "process_alive", "set_parent_death_signal", "in_forkserver",
           "arm_worker", "arm_forkserver"]

POLL_SECONDS = 0.5
"""How often a watchdog checks that the run is still there. [ours]"""

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
_EXIT_CODE = 70  # what a watchdog's process exits with (no one reads it: its parent is gone)
_FORKSERVER_CMD = "from multiprocessing.forkserver import main"


def process_start_time(pid: int) -> str | None:
    """The kernel's start time of ``pid`` (``/proc/<pid>/stat`` field 22), or ``None`` where there
    is no such process or no ``/proc``; with the PID it names one process even after PID reuse."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except OSError:
        return None
    fields = stat[stat.rfind(b")") + 2:].split()  # after "pid (comm) ": state is field 3
    return fields[19].decode() if len(fields) > 19 else None


def process_alive(pid: int, start_time: str | None = None) -> bool:
    """Whether ``pid`` runs: not gone, not a zombie, and (given ``start_time``) the same process."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            stat = f.read()
    except FileNotFoundError:
        return False
    except OSError:  # no /proc: ask the kernel (a zombie then counts as alive)
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True
    fields = stat[stat.rfind(b")") + 2:].split()
    if not fields or fields[0] in (b"Z", b"X"):
        return False
    return start_time is None or len(fields) <= 19 or fields[19].decode() == start_time


def set_parent_death_signal(sig: int = signal.SIGKILL) -> bool:
    """Ask the kernel to send ``sig`` to this process when its parent dies (Linux). The signal is
    tied to the parent *thread* that forked this process, so use it only under a parent that forks
    from one thread (the forkserver). Returns whether it was set."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch(gone, name: str) -> None:
    def loop() -> None:
        while True:
            if gone():
                os._exit(_EXIT_CODE)
            time.sleep(POLL_SECONDS)

    threading.Thread(target=loop, name=name, daemon=True).start()


def arm_worker(run_pid: int, run_start_time: str | None = None) -> None:
    """Make this worker end when the run ``run_pid`` (started at ``run_start_time``) ends."""
    parent = os.getppid()
    if parent != run_pid:  # a forkserver's child: its parent forks from one thread
        set_parent_death_signal()
        if os.getppid() != parent:  # the parent died before the signal was set
            os._exit(_EXIT_CODE)
    if not process_alive(run_pid, run_start_time):
        os._exit(_EXIT_CODE)
    _watch(lambda: not process_alive(run_pid, run_start_time), "run-lifeline")


def in_forkserver() -> bool:
    """Whether this process is a multiprocessing forkserver."""
    return any(_FORKSERVER_CMD in arg for arg in getattr(sys, "orig_argv", sys.argv))


def arm_forkserver() -> bool:
    """In a forkserver, end it when its parent (the run that started it) is gone; elsewhere nothing.
    Only ``os.getppid`` runs in the watchdog: the forkserver forks while it runs. Returns whether it
    armed."""
    if not in_forkserver():
        return False
    parent = os.getppid()
    _watch(lambda: os.getppid() != parent, "forkserver-lifeline")
    return True
