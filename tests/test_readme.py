"""Every ```python block of README.md runs as written.

Each block is written to a file of its own and run as a script in a fresh interpreter, as a reader
who copies it would: cwd = the repository root, the repository on ``PYTHONPATH`` (as
``scripts/setup.sh``'s editable install puts it), ``TMPDIR`` and ``XDG_CACHE_HOME`` in a temporary
directory, a timeout. A block fails the test when it exits non-zero or times out; the failure
shows the block and its stderr. Blocks run without an ``if __name__ == "__main__":`` guard unless
they have one, so this also checks that the library needs none by default.

```bash blocks (and every other non-python block) are not run: they set the machine up or start
experiments that take minutes to hours. The blocks import torch, torchrl and PyBullet, and may
measure physics, so running them is marked ``slow``; the extraction itself is tested fast.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BLOCK_TIMEOUT_S = 600  # a block that measures physics on a busy 2-core machine takes minutes at most

_FENCE = re.compile(r"^(?P<indent>[ \t]*)(?P<fence>`{3,}|~{3,})[ \t]*(?P<info>[^\n`]*)$")


def python_blocks(markdown: str) -> list[tuple[int, str]]:
    """``(line of the opening fence, code)`` of every fenced block whose info string starts with
    ``python`` (CommonMark fences: ``` or ~~~, at least three, closed by the same character at
    least as long; the fence's indentation is removed from the code)."""
    blocks = []
    lines = markdown.splitlines()
    i = 0
    while i < len(lines):
        opening = _FENCE.match(lines[i])
        if opening is None:
            i += 1
            continue
        fence, indent = opening["fence"], opening["indent"]
        language = opening["info"].split()[0].lower() if opening["info"].strip() else ""
        body, j = [], i + 1
        while j < len(lines):
            closing = _FENCE.match(lines[j])
            if (closing is not None and closing["fence"][0] == fence[0] and len(closing["fence"]) >= len(fence)
                    and not closing["info"].strip()):
                break
            body.append(lines[j][len(indent):] if lines[j].startswith(indent) else lines[j].lstrip())
            j += 1
        if language == "python":
            blocks.append((i + 1, textwrap.dedent("\n".join(body)) + "\n"))
        i = j + 1
    return blocks


def test_python_blocks_are_found_and_bash_blocks_left_out():
    markdown = textwrap.dedent("""\
        Intro.

        ```bash
        rm -rf /
        ```

        ```python
        print("one")
        ```

        - a list item with an indented block:

          ~~~~ Python
          x = 1
          ```
          print(x)
          ~~~~

        ```py
        print("not python by its info string")
        ```
        """)
    assert python_blocks(markdown) == [(7, 'print("one")\n'), (13, "x = 1\n```\nprint(x)\n")]


README_BLOCKS = python_blocks(README.read_text(encoding="utf-8"))

EXPECTED_STDOUT = {
    # the TorchRL block: a 3-step rollout's reward of 8 model robots, then target_bearing of 2 physics envs
    "StepCounter()).rollout(3)": "torch.Size([8, 3, 1])\ntorch.Size([2, 3, 1])\n",
    # the Gymnasium block: the action space, the step index after 3 steps and the info; PPO's steps
    'gym.make("qdsega/LeggedRobot-v0"': "[4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4, 4] [3] {'model': 'physics'}\n64\n",
    # the public API block: the operators' shapes, a gain per experiment and their Q-tables, a 5-step physics rollout
    "qtable_policy(qdsega.population[0]": ("torch.Size([3, 6, 6]) torch.Size([3, 6, 12])\ntorch.Size([2]) "
                                           "torch.Size([2, 10, 10])\ntorch.Size([5, 1])\n"),
}
"""What a README block prints (its distinct lines), by a line of its code: running is not enough."""


def expected_stdout(code: str) -> str:
    (expected,) = [out for snippet, out in EXPECTED_STDOUT.items() if snippet in code]
    return expected


def test_the_readme_has_python_blocks():
    assert README_BLOCKS, "README.md has no ```python block: the block test below would check nothing"
    for _, code in README_BLOCKS:  # each block says what it prints
        assert expected_stdout(code)


@pytest.mark.slow
@pytest.mark.parametrize("line, code", README_BLOCKS, ids=[f"README.md:{line}" for line, _ in README_BLOCKS])
def test_readme_python_block_runs(line, code, tmp_path):
    script = tmp_path / f"readme_block_line{line}.py"
    script.write_text(code, encoding="utf-8")
    env = {
        # block-buffered output (a pipe's default), so each process writes its lines whole: unbuffered, the
        # ParallelEnv's workers' prints interleave mid-line ("torch.Size(..)torch.Size(..)")
        **{k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"},
        "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p),
        "TMPDIR": str(tmp_path),
        "XDG_CACHE_HOME": str(tmp_path / "cache"),
    }
    # its own session, so a timeout ends the block's worker processes too
    proc = subprocess.Popen([sys.executable, str(script)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=BLOCK_TIMEOUT_S)
        outcome = f"exit status {proc.returncode}"
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        stdout, stderr = proc.communicate()
        outcome = f"no exit within {BLOCK_TIMEOUT_S} s"
    if proc.returncode != 0:
        pytest.fail(
            f"README.md block at line {line} failed ({outcome}):\n{code}\n"
            f"--- stderr (last 4000 chars) ---\n{stderr[-4000:]}\n--- stdout (last 1000 chars) ---\n{stdout[-1000:]}",
            pytrace=False,
        )
    # PyBullet's own lines aside; worker processes re-run an unguarded top (so lines may repeat)
    printed = {ln for ln in stdout.splitlines() if not ln.startswith(("pybullet build time", "argv[0]="))}
    assert printed == set(expected_stdout(code).splitlines()), f"README.md block at line {line} printed:\n{stdout}"
