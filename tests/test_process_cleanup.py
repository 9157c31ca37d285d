"""Nothing outlives its run: a run measuring with ``workers=2`` that dies by SIGKILL leaves none of
the processes it started (forkserver, measurement workers, resource tracker) behind."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from envs.transitions.lifeline import in_forkserver, process_alive, process_start_time
from proc_helpers import cmdline, descendants

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")

# a run that starts two measurement workers and keeps them measuring until it is killed
RUN = textwrap.dedent("""
    import sys
    import torch
    from envs.transitions.measured_model import PostureTransitionModel

    if __name__ == "__main__":
        model = PostureTransitionModel(workers=2, private_cache=True)
        gen = torch.Generator().manual_seed(0)
        first = True
        while True:
            src = torch.randint(0, 4, (8, 12), generator=gen)
            dst = torch.randint(0, 4, (8, 12), generator=gen)
            model(src, dst)
            if first:
                print("measuring", flush=True)
                first = False
""")


@pytest.mark.slow
def test_sigkill_of_a_run_leaves_none_of_its_processes(tmp_path):
    script = tmp_path / "run.py"
    script.write_text(RUN)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    tree: dict[int, str | None] = {}
    proc = subprocess.Popen([sys.executable, str(script)], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stdout:  # pybullet prints its own lines first
            if line.strip() == "measuring":  # the workers have measured a first batch
                break
        else:
            pytest.fail(f"the run ended before measuring: {proc.stderr.read()}")
        time.sleep(1.0)  # the workers are mid-measurement of later batches
        tree = {pid: process_start_time(pid) for pid in descendants(proc.pid)}
        # the forkserver, its two workers and the resource tracker
        assert len(tree) >= 4, {pid: cmdline(pid) for pid in tree}
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        deadline = time.monotonic() + 5.0
        while True:
            left = [pid for pid, start in tree.items() if start is not None and process_alive(pid, start)]
            if not left or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert not left, {pid: cmdline(pid) for pid in left}
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for pid, start in tree.items():  # a failed check leaves nothing running either
            if start is not None and process_alive(pid, start):
                os.kill(pid, signal.SIGKILL)
        proc.stdout.close()
        proc.stderr.close()


def test_lifeline_helpers():
    me = os.getpid()
    start = process_start_time(me)
    assert start is not None and process_alive(me, start)
    assert not process_alive(me, start + "0")  # another process that got the same PID
    assert not in_forkserver()  # the forkserver guard arms nothing outside a forkserver
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    assert not process_alive(child.pid)
