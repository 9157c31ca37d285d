"""The C kernel's interface: its one struct mirrors QLBlock, its reward enum mirrors RewardKind,
and every TaskConfig threshold and coefficient reaches it (no task literals in C)."""

import ctypes
import re

import pytest
import torch

from envs.task import RewardKind, Task, TaskConfig
from qdsega_torch.learning import _kernels
from qdsega_torch.learning.qlearning import QLearningConfig, fast_backend_available, learn
from qdsega_torch.learning.qlearning_fast import QLBlock, TASK_FIELDS

SOURCE = _kernels.source_path("qlearning").read_text()
needs_fast = pytest.mark.skipif(not fast_backend_available(), reason="no working C compiler")


def c_struct_fields():
    body = re.search(r"typedef struct ql_block \{(.*?)\} ql_block;", SOURCE, re.S).group(1)
    body = re.sub(r"/\*.*?\*/", "", body, flags=re.S)
    fields = []
    for decl in filter(None, (d.strip() for d in body.split(";"))):
        m = re.fullmatch(r"(?:const\s+)?(\w+)\s*(\*?)\s*(\w+)", decl)
        assert m, f"unparsable field declaration {decl!r} (one field per declaration)"
        ctype, pointer, name = m.groups()
        fields.append((name, "pointer" if pointer else ctype))
    return fields


def test_struct_mirrors_the_c_struct_by_name_and_type():
    as_c = {ctypes.c_int64: "int64_t", ctypes.c_double: "double", ctypes.c_void_p: "pointer"}
    python = [(name, as_c[t]) for name, t in QLBlock._fields_]
    assert python == c_struct_fields()


def test_reward_enum_mirrors_reward_kind():
    c_enum = {m.group(1): int(m.group(2)) for m in re.finditer(r"QL_REWARD_(\w+)\s*=\s*(\d+)", SOURCE)}
    assert c_enum == {kind.name: int(kind) for kind in RewardKind}


def test_every_task_field_is_a_taskconfig_field_and_no_literals_remain():
    assert set(TASK_FIELDS) <= set(TaskConfig.__dataclass_fields__)
    code = re.sub(r"/\*.*?\*/", "", SOURCE, flags=re.S)
    for literal in ("15.0", "45.0", "50.0", "100.0", "200.0"):
        assert literal not in code, literal


@needs_fast
def test_loader_checks_sizeof():
    lib = _kernels.load_library("qlearning")
    lib.qdsega_qlearn_block_size.restype = ctypes.c_int64
    assert lib.qdsega_qlearn_block_size() == ctypes.sizeof(QLBlock)


@needs_fast
@pytest.mark.parametrize("reward", ["progress", "adjusted"])
def test_kernel_reads_every_threshold_and_coefficient_from_taskconfig(reward):
    g = torch.Generator().manual_seed(11)
    unit = TaskConfig().unit_m
    delta = torch.randn(3, 6, 6, 3, generator=g) * torch.tensor([0.4 * unit, 0.3 * unit, 0.2]) + torch.tensor(
        [0.1 * unit, 0.0, 0.0])
    tables = (delta, torch.rand(3, 6, 6, generator=g) < 0.1, torch.rand(3, 6, 6, generator=g) < 0.01,
              torch.tensor([0, 3, 5]))
    odd = TaskConfig(reach_radius=3.0, stuck_penalty=-7.0, ahead_bin_deg=5.0, side_bin_deg=20.0, ahead_coef=30.0,
                     side_approach_coef=11.0, side_recede_coef=333.0, progress_coef=70.0)
    cfg = QLearningConfig(trials=12, steps=40, temperature_decay=0.2, block_trials=5)
    results = {}
    for task in (TaskConfig(), odd):
        for backend in ("fast", "reference"):
            q = torch.zeros(3, 6, 6)
            results[task, backend] = learn(q, *tables, config=cfg, backend=backend,
                                           task=Task(target="moving", reward=reward, config=task, head_offset_m=0.15),
                                           generators=[torch.Generator().manual_seed(b) for b in range(3)])
    for task in (TaskConfig(), odd):
        fast, ref = results[task, "fast"], results[task, "reference"]
        assert torch.equal(fast.action_counts, ref.action_counts)
        assert torch.equal(fast.bearing_counts, ref.bearing_counts)
        torch.testing.assert_close(fast.trial_return, ref.trial_return, rtol=1e-9, atol=1e-6)
    # and the odd settings do change what is learned
    assert not torch.equal(results[TaskConfig(), "fast"].trial_return, results[odd, "fast"].trial_return)
