"""Measuring posture transitions in PyBullet: the robot, the worker pool and the plan that feeds it.

This module simulates and stores nothing: :class:`TransitionMeasurer` turns pair keys into
measured motions, :mod:`envs.transitions.store` keeps them, and
:class:`envs.transitions.measured_model.PostureTransitionModel` puts the two together.

Measurement semantics
---------------------
A pair ``(src, dst)`` is measured as::

    robot.reset(src)                     # canonical settle, body at pose (0, 0, 0)
    settled = robot.pose()
    state = robot.save_state()
    for dst in destinations_of(src):     # one settle per source ("source reuse")
        robot.restore_state(state, src)
        robot.step_posture(dst)
        delta = envs.frames.relative(settled, robot.pose())   # body frame of the robot at src
        stuck = envs.task.is_stuck(robot.belly_contact(), robot.fallen())

The step always starts from a restored state, even for a single pair, so a pair's
result is bit-identical whether it is measured alone, together with other
destinations of its source, in this process or in a worker process, and whatever
the number of workers, and whatever the worker measured before (the tests check this; until
2026-12-24 it failed in rare histories: PyBullet's restoreState kept contact points the restored state had
not saved, so a settle after a step that ended on the belly could land millimetres away, and a fresh main
job beside three other jobs measured the 8 pairs of one source differently; :meth:`LeggedRobot._restore
<envs.robot.LeggedRobot._restore>` now empties the contact manifolds first). ``delta`` is ``(dx, dy, dyaw)``: metres
forward and to the left in the body frame of the settled robot at ``src``, and the
counter-clockwise yaw change in radians; :func:`envs.frames.compose` applies it to a
world pose. It is computed in float64 and returned as float32.

Workers
-------
``workers=1`` (the default of :class:`~envs.transitions.measured_model.PostureTransitionModel`) measures in
this process. ``workers >= 2`` uses a process pool (the ``forkserver`` start method where
available, else ``spawn``), created on first need; each worker owns one LeggedRobot (one
BulletClient), built once and reused. A call's missing pairs are grouped by source and each group
(or, when there are fewer groups than workers, a balanced piece of one, see :func:`plan_pieces`)
is one task, so a worker round trip carries tens of pairs and the source settles once per task.

Both start methods re-run the main script in every worker, so a script that asks for
``workers >= 2`` needs the ``if __name__ == "__main__":`` guard around its top-level code. Without
it the pool breaks; the measurer looks for that case before it starts the pool and raises a
``RuntimeError`` that names the script's line and the fix.

The workers and the forkserver end with the run that started them, whatever signal ended it
(SIGKILL included): each watches the run and exits about a second after it is gone (see
:mod:`envs.transitions.lifeline`).
"""

from __future__ import annotations

import ast
import concurrent.futures as _cf
import heapq
import math
import multiprocessing as _mp
import os
import signal
import sys
import time
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..frames import relative
from ..posture import NUM_POSTURES, posture_from_index
from ..robot import LeggedRobot, RobotConfig
from .lifeline import arm_worker, process_start_time
from .store import FLAG_BELLY, FLAG_FALLEN

__all__ = [
    "TransitionMeasurer", "MeasuredPairs", "measure_group", "plan_pieces",
    "SETTLE_OVERHEAD_SUBSTEPS", "PAIR_OVERHEAD_SUBSTEPS", "MIN_PIECE_PAIRS", "PIECES_PER_WORKER",
]

# The plan's cost model, in units of one physics substep (``stepSimulation``) of worker time. Only how
# the work is cut into tasks depends on it, never a result, and only the ratio of a settle's cost to
# a pair's matters (scaling both leaves the best plan unchanged). At the default RobotConfig that
# ratio is (240 + 35) / (35 + 1.5) = 7.5; a quick timing of LeggedRobot on the 2-core machine
# (settled_state of fresh sources vs restore + step_posture, each divided by the time of a bare
# stepSimulation) gave 6.9 and 7.5 in two runs.
SETTLE_OVERHEAD_SUBSTEPS = 35.0
"""What a settle (one per task) costs beyond its ``settle_substeps`` physics steps: restoring the
pristine world, placing the joints, saving the state, and the task's round trip to a worker. The
value dates from the pool's first version (commit 997b911), which records no derivation; the
timing above is our check that the ratio it gives is right to about 10%."""
PAIR_OVERHEAD_SUBSTEPS = 1.5
"""What a pair costs beyond its ``substeps`` physics steps: restoring the settled state,
re-commanding the motors, reading the pose and the contacts (a few Bullet calls); same origin."""
MIN_PIECE_PAIRS = 4
"""The plan never proposes cutting a source into pieces of fewer destinations: a settle costs about
7.5 pairs, so such a piece would be mostly settle. [ours]"""
PIECES_PER_WORKER = (1, 2, 3, 4)
"""The plans tried cut the work into about ``m`` pieces per worker for each ``m`` here, besides never
cutting a source: more pieces even out the loads, each costs one more settle of its source. [ours]"""


# =============================================================================== one source, one robot
def measure_group(robot: LeggedRobot, src: np.ndarray, dsts: np.ndarray):
    """Measure ``src -> dst`` for every row of ``dsts`` with one settle of ``src``.

    Returns ``(settled pose [3], pose after each step [k, 3], flags [k] uint8, substeps [k] int16)``.
    """
    state, settled_pose = robot.settled_state(src)  # settles src once per process (LRU)
    settled = np.asarray(settled_pose, dtype=np.float64)
    k = len(dsts)
    after = np.empty((k, 3), dtype=np.float64)
    flags = np.zeros(k, dtype=np.uint8)
    substeps = np.zeros(k, dtype=np.int16)
    for i in range(k):
        robot.restore_state(state, src)
        info = robot.step_posture(dsts[i])
        after[i] = info.pose_after
        flags[i] = (FLAG_BELLY if info.belly_contact else 0) | (FLAG_FALLEN if info.fallen else 0)
        substeps[i] = info.substeps
    return settled, after, flags, substeps


# =============================================================================== worker processes
_WORKER_ROBOT: LeggedRobot | None = None


def _worker_init(config: RobotConfig, run_pid: int | None = None, run_start_time: str | None = None) -> None:
    global _WORKER_ROBOT
    # Ctrl-C reaches the whole foreground process group; the parent decides when to stop (the
    # recipes finish the generation and checkpoint), and a worker killed by it would break the pool.
    # First, so that no wait below can be cut by it: starting the lifeline thread waits for the thread, and a
    # Ctrl-C there killed a worker under load (the pool broke; the ctrl-c test saw it in CI).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if run_pid is not None:
        arm_worker(run_pid, run_start_time)  # end with the run, whatever signal ended it
    _WORKER_ROBOT = LeggedRobot(config)


def _worker_ping(hold_s: float = 0.0) -> int:
    # holding the answer a moment hands the next ping to another worker, so that a round of pings reaches
    # workers still in their initializer instead of being answered by the first one ready
    time.sleep(hold_s)
    return os.getpid()


_PING_HOLD_S = 0.05
_START_TIMEOUT_S = 600.0
"""How long :meth:`TransitionMeasurer.start` waits for every worker to answer (each builds a robot first)."""


def _worker_measure(src: np.ndarray, dsts: np.ndarray):
    assert _WORKER_ROBOT is not None, "transition worker was not initialised"
    t0, c0 = time.perf_counter(), time.process_time()
    out = measure_group(_WORKER_ROBOT, src, dsts)
    return out + (time.perf_counter() - t0, time.process_time() - c0)


def _start_method() -> str:
    return "forkserver" if "forkserver" in _mp.get_all_start_methods() else "spawn"


def pool_context():
    if _start_method() == "forkserver":
        ctx = _mp.get_context("forkserver")
        # workers fork from a server that already imported this module (torch, pybullet): fast start
        # (the lifeline first: it ends the forkserver when the run is gone, see envs.transitions.lifeline)
        ctx.set_forkserver_preload([f"{__package__}._forkserver_lifeline", __name__])
        return ctx
    return _mp.get_context("spawn")


def _is_main_guard(node: ast.AST) -> bool:
    """``if __name__ == "__main__":`` (either operand order)."""
    if not (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)):
        return False
    test = node.test
    if len(test.ops) != 1 or not isinstance(test.ops[0], ast.Eq):
        return False
    sides = [test.left, test.comparators[0]]
    return (any(isinstance(s, ast.Name) and s.id == "__name__" for s in sides)
            and any(isinstance(s, ast.Constant) and s.value == "__main__" for s in sides))


def _contains(node: ast.AST, line: int) -> bool:
    return node.lineno <= line <= (node.end_lineno or node.lineno)


def _guarded(statements: list[ast.stmt], line: int) -> bool:
    """Whether ``line`` lies in the body of an ``if __name__ == "__main__":`` among ``statements``,
    at any depth (``try:``/``with``/... around the guard count too)."""
    for node in statements:
        if not _contains(node, line):
            continue
        if _is_main_guard(node):
            return any(_contains(s, line) for s in node.body)  # ``else:`` of the guard runs in workers
        children = []
        for field in ("body", "orelse", "finalbody", "handlers", "cases"):
            for child in getattr(node, field, None) or []:
                if isinstance(child, (ast.ExceptHandler, ast.match_case)):
                    children.extend(child.body)
                elif isinstance(child, ast.stmt):
                    children.append(child)
        return _guarded(children, line)
    return False


def unguarded_main_line() -> tuple[str, int] | None:
    """``(script, line)`` when this call comes from top-level code of the main script that is not
    under ``if __name__ == "__main__":`` -- code a spawn/forkserver worker re-runs -- else ``None``.

    ``None`` also when it cannot tell (no script file: a REPL, ``python -c``, a notebook; a call
    from a thread; an unreadable source): the pool then starts and a broken pool says what to check.
    """
    main = sys.modules.get("__main__")
    if main is None or getattr(main, "__name__", None) != "__main__":
        return None  # this process is itself a worker (its main is ``__mp_main__``)
    if not getattr(main, "__file__", None):
        return None  # spawn re-runs only a main that has a file
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_globals is main.__dict__ and frame.f_code.co_name == "<module>"):
        frame = frame.f_back
    if frame is None:
        return None
    script, line = frame.f_code.co_filename, frame.f_lineno
    try:
        tree = ast.parse(Path(script).read_text(), filename=script)
    except (OSError, SyntaxError, ValueError, UnicodeDecodeError):
        return None
    return None if _guarded(tree.body, line) else (script, line)


def _guard_message(script: str, line: int, workers: int) -> str:
    return (
        f"PostureTransitionModel(workers={workers}) starts worker processes, and each worker re-runs the "
        f"main script {script} (the {_start_method()} start method); "
        f"the call at line {line} is not under `if __name__ == \"__main__\":`, so the workers would run "
        "it again and the pool would break. Put the script's top-level code under "
        "`if __name__ == \"__main__\":`, or measure in this process with workers=1 (the default)."
    )


_BROKEN_POOL_HINT = (
    "a transition-model worker process died; the pool will be recreated on the next call. If this "
    "happened on the first measurement of a script, check that its top-level code is under "
    "`if __name__ == \"__main__\":` (the workers re-run the main script), or use workers=1."
)


# =============================================================================== the plan
def plan_pieces(groups, workers: int, settle_cost: float, pair_cost: float, min_piece: int = MIN_PIECE_PAIRS):
    """Split source groups into tasks for ``workers`` processes, minimising the estimated makespan.

    ``groups``: list of ``(src_index, dst_indices)``. Splitting a group costs one more settle, so
    it is only done when there are too few groups to keep every worker busy. Returns the tasks
    in longest-first order (the pool hands them out as workers free up: LPT list scheduling)::

        groups  A: 9 dsts   B: 2 dsts            workers = 2
        plans   never cut:  [A9] [B2]            -> loads  settle+9p | settle+2p
                cut A:      [A5] [A4] [B2]       -> loads  settle+5p | 2 settle+6p   (kept if smaller max)
    """
    total = sum(len(d) for _, d in groups)
    caps = {None}
    for m in PIECES_PER_WORKER:
        caps.add(max(min_piece, math.ceil(total / (m * workers))))
    best = None
    for cap in sorted(caps, key=lambda c: -1 if c is None else -c):  # fewest pieces first: ties keep them
        pieces = []
        for s, d in groups:
            n = 1 if cap is None else max(1, math.ceil(len(d) / cap))
            pieces.extend((s, part) for part in np.array_split(d, n) if len(part))
        pieces.sort(key=lambda p: (-len(p[1]), p[0]))
        loads = [0.0] * workers
        for _, part in pieces:
            heapq.heapreplace(loads, loads[0] + settle_cost + len(part) * pair_cost)
        makespan = max(loads)
        if best is None or makespan < best[0] - 1e-9:
            best = (makespan, pieces)
    return best[1]


# =============================================================================== the measurer
@dataclass
class MeasuredPairs:
    """What one :meth:`TransitionMeasurer.measure` call measured, grouped by source.

    Attributes:
        keys: int64 ``[k]``, ``src_index * 4**12 + dst_index`` of each pair (the store's key).
        delta: float64 ``[k, 3]``, body-frame ``(dx, dy, dyaw)`` (see the module docstring).
        flags: uint8 ``[k]``, ``FLAG_BELLY | FLAG_FALLEN`` bits after the step.
        substeps: int16 ``[k]``, physics steps the step took.
        worker_seconds: float, wall time the worker processes spent measuring (0 for ``workers=1``).
        worker_cpu_seconds: float, their CPU time.
    """

    keys: np.ndarray
    delta: np.ndarray
    flags: np.ndarray
    substeps: np.ndarray
    worker_seconds: float = 0.0
    worker_cpu_seconds: float = 0.0


def _genes_of(idx) -> np.ndarray:
    return posture_from_index(torch.as_tensor(idx, dtype=torch.int64)).numpy()


class TransitionMeasurer:
    """Measures pair keys with one robot in this process (``workers=1``) or a pool of ``workers``
    processes, each with its own robot. Robot and pool are created on first need; :meth:`close`
    frees them. Not thread-safe: the model serialises calls."""

    def __init__(self, config: RobotConfig, workers: int):
        self.config = config
        self.workers = workers
        self._robot: LeggedRobot | None = None
        self._pool: _cf.ProcessPoolExecutor | None = None
        self.worker_pids: frozenset[int] = frozenset()
        """The pool's processes, once :meth:`start` has seen each answer (empty before, and with ``workers=1``)."""

    def start(self) -> None:
        """Create the robot (workers=1) or the pool with every worker's robot (workers >= 2) now.

        Returns when every worker has answered a ping, so has run its initializer (its robot built, Ctrl-C
        ignored): the pool starts its processes one a submit and one ready worker can answer all of a
        round's pings, so rounds go on until ``workers`` distinct processes have answered. The answering
        processes are :attr:`worker_pids`."""
        if self.workers == 1:
            self._local_robot()
            return
        pool = self._get_pool()
        answered: set[int] = set()
        deadline = time.monotonic() + _START_TIMEOUT_S
        try:
            while len(answered) < self.workers:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"{self.workers - len(answered)} of {self.workers} transition-model workers "
                                       f"did not start within {_START_TIMEOUT_S:.0f} s")
                futures = [pool.submit(_worker_ping, _PING_HOLD_S) for _ in range(self.workers)]
                answered.update(f.result() for f in futures)
        except BrokenProcessPool as exc:
            self._forget_pool()
            raise RuntimeError(_BROKEN_POOL_HINT) from exc
        self.worker_pids = frozenset(answered)

    def measure(self, keys: np.ndarray) -> MeasuredPairs:
        """Measure the (sorted, unique) pair keys."""
        src_all = keys // NUM_POSTURES
        dst_all = keys % NUM_POSTURES
        starts = np.flatnonzero(np.r_[True, src_all[1:] != src_all[:-1]])
        groups = [(int(src_all[a]), dst_all[a:b]) for a, b in zip(starts, np.r_[starts[1:], len(keys)])]
        results = []  # (src_index, dst_indices, settled, after, flags, substeps)
        worker_seconds = worker_cpu_seconds = 0.0
        if self.workers == 1:
            robot = self._local_robot()
            for s, d in groups:
                results.append((s, d) + measure_group(robot, _genes_of(s), _genes_of(d)))
        else:
            cfg = self.config
            pieces = plan_pieces(groups, self.workers,
                                 settle_cost=cfg.settle_substeps + SETTLE_OVERHEAD_SUBSTEPS,
                                 pair_cost=cfg.substeps + PAIR_OVERHEAD_SUBSTEPS)
            pool = self._get_pool()
            try:
                futures = [(s, d, pool.submit(_worker_measure, _genes_of(s), _genes_of(d))) for s, d in pieces]
                for s, d, f in futures:
                    res = f.result()
                    results.append((s, d) + res[:4])
                    worker_seconds += res[4]
                    worker_cpu_seconds += res[5]
            except BrokenProcessPool as exc:
                self._forget_pool()
                raise RuntimeError(_BROKEN_POOL_HINT) from exc
        out_keys, out_delta, out_flags, out_sub = [], [], [], []
        for s, d, settled, after, flags, substeps in results:
            delta = relative(torch.from_numpy(settled).expand(len(d), 3), torch.from_numpy(after)).numpy()
            out_keys.append(s * NUM_POSTURES + np.asarray(d, dtype=np.int64))
            out_delta.append(delta)
            out_flags.append(flags)
            out_sub.append(substeps)
        return MeasuredPairs(np.concatenate(out_keys), np.concatenate(out_delta), np.concatenate(out_flags),
                             np.concatenate(out_sub), worker_seconds, worker_cpu_seconds)

    def close(self) -> None:
        """Shut the pool down and free the in-process robot. Idempotent."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._forget_pool()
        if self._robot is not None:
            self._robot.close()
            self._robot = None

    def _forget_pool(self) -> None:
        # a broken or shut pool: the next call makes a new one, whose workers start() has not seen
        self._pool, self.worker_pids = None, frozenset()

    def _local_robot(self) -> LeggedRobot:
        if self._robot is None:
            self._robot = LeggedRobot(self.config)
        return self._robot

    def _get_pool(self) -> _cf.ProcessPoolExecutor:
        if self._pool is None:
            where = unguarded_main_line()
            if where is not None:
                raise RuntimeError(_guard_message(*where, self.workers))
            self._pool = _cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=pool_context(),
                initializer=_worker_init,
                initargs=(self.config, os.getpid(), process_start_time(os.getpid())),
            )
        return self._pool
