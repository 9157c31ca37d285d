"""PostureTransitionModel: measurement semantics, caching, persistence, corruption recovery, workers,
and its modules (envs.transitions.measurement: the plan and the main-guard check; envs.transitions.store:
the shard format, byte for byte).

A pair costs one physics step (~35 substeps, ~15 ms) plus one settle (~0.1 s) per source, so the
tests share one reference measurement and otherwise measure a handful of pairs each.
"""

import ast
import math
import multiprocessing
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from envs.frames import compose, relative
from envs.posture import posture_index
from envs.robot import LeggedRobot, RobotConfig
from envs.task import is_stuck
from envs.transitions.measurement import (
    MIN_PIECE_PAIRS, PAIR_OVERHEAD_SUBSTEPS, SETTLE_OVERHEAD_SUBSTEPS, _guarded, measure_group, plan_pieces,
)
from envs.transitions.measured_model import SHARD_MAGIC, PostureTransitionModel
from envs.transitions.store import SHARD_RECORD, encode_shard, read_shard

ROOT = Path(__file__).resolve().parents[1]

KEYS = ("delta", "stuck", "fallen", "belly_contact")


def population(n: int = 5, seed: int = 0) -> torch.Tensor:
    return torch.randint(0, 4, (n, 12), generator=torch.Generator().manual_seed(seed))


def all_pairs(pop: torch.Tensor, sources: int) -> tuple[torch.Tensor, torch.Tensor]:
    n = pop.shape[0]
    src = pop[:sources].repeat_interleave(n, 0)
    dst = pop.repeat(sources, 1)
    return src, dst


def assert_same(a, b) -> None:
    assert a.batch_size == b.batch_size
    for k in KEYS:
        assert torch.equal(a[k], b[k]), k


def shards(path: Path) -> list[Path]:
    return sorted(path.glob("*.shard"))


@pytest.fixture(scope="module")
def pop() -> torch.Tensor:
    return population()


@pytest.fixture(scope="module")
def reference(pop):
    """20 pairs (4 sources x 5 destinations) measured grouped by source, in-process."""
    src, dst = all_pairs(pop, 4)
    with PostureTransitionModel(workers=1, private_cache=True) as model:
        out = model(src, dst)
        assert model.misses == 20
    return src, dst, out


# --------------------------------------------------------------------------- frames and semantics


def test_frame_convention_forward_after_left_turn_moves_plus_y():
    turned = torch.tensor([0.0, 0.0, math.pi / 2], dtype=torch.float64)
    moved = compose(turned, torch.tensor([0.1, 0.0, 0.0], dtype=torch.float64))
    assert torch.allclose(moved, torch.tensor([0.0, 0.1, math.pi / 2], dtype=torch.float64), atol=1e-12)
    # relative() is compose()'s inverse: the body-frame delta is recovered wherever the robot stands
    start = torch.tensor([0.3, -0.2, 2.5], dtype=torch.float64)
    delta = torch.tensor([0.05, -0.01, 0.2], dtype=torch.float64)
    assert torch.allclose(relative(start, compose(start, delta)), delta, atol=1e-12)


def test_delta_is_relative_pose_change_measured_as_documented(pop, reference):
    src, dst, ref = reference
    robot = LeggedRobot(RobotConfig())
    try:
        robot.reset(src[1].numpy())
        settled = torch.tensor(robot.pose(), dtype=torch.float64)
        state = robot.save_state()
        robot.restore_state(state, src[1].numpy())
        info = robot.step_posture(dst[1].numpy())
        after = torch.tensor(robot.pose(), dtype=torch.float64)
        belly, fallen = robot.belly_contact(), robot.fallen()
    finally:
        robot.close()
    assert torch.equal(ref["delta"][1], relative(settled, after).to(torch.float32))
    assert bool(ref["belly_contact"][1]) == belly == info.belly_contact
    assert bool(ref["fallen"][1]) == fallen
    assert torch.equal(ref["stuck"], is_stuck(ref["belly_contact"], ref["fallen"]))


# --------------------------------------------------------------------------- shapes and errors


def test_output_shapes_dtypes_device(reference):
    src, dst, out = reference
    assert out.batch_size == torch.Size([20])
    assert out.device == src.device
    assert out["delta"].shape == (20, 3) and out["delta"].dtype == torch.float32
    for k in ("stuck", "fallen", "belly_contact"):
        assert out[k].shape == (20,) and out[k].dtype == torch.bool
    assert torch.isfinite(out["delta"]).all()
    # the settled pose is the body frame: a posture step moves a few cm at most
    assert out["delta"][:, :2].abs().max() < 0.2


def test_bad_inputs_raise_clear_errors(pop):
    model = PostureTransitionModel(workers=1, private_cache=True)
    with pytest.raises(ValueError, match="shape"):
        model(pop[:, :11], pop[:, :11])
    with pytest.raises(ValueError, match="same shape"):
        model(pop[:3], pop[:2])
    with pytest.raises(ValueError, match="dtype"):
        model(pop.float(), pop)
    bad = pop.clone()
    bad[0, 4] = 4
    with pytest.raises(ValueError, match="leg 4"):
        model(pop, bad)
    with pytest.raises(ValueError, match="population"):
        model.table(pop[0])
    with pytest.raises(ValueError, match="workers"):
        PostureTransitionModel(workers=0)
    with pytest.raises(TypeError, match="RobotConfig"):
        PostureTransitionModel({"body_length": 0.5})
    assert model.misses == 0
    empty = model(pop[:0], pop[:0])
    assert empty.batch_size == torch.Size([0]) and empty["delta"].shape == (0, 3)
    model.close()
    with pytest.raises(RuntimeError, match="closed"):
        model(pop[:1], pop[:1])


# --------------------------------------------------------------------------- in-memory cache


def test_second_call_is_a_cache_hit_and_table_prefetch(pop):
    model = PostureTransitionModel(workers=1, private_cache=True)
    tri = pop[:3]
    assert model.prefetch(tri[[0, 0]], tri[[1, 2]]) == 2
    assert model.prefetch(tri[[0, 0]], tri[[1, 2]]) == 0
    table = model.table(tri)  # 3 x 3, 2 pairs cached already
    assert table.batch_size == torch.Size([3, 3])
    assert model.misses == 9
    hits = model.hits
    again = model.table(tri)
    assert model.misses == 9 and model.hits == hits + 9
    assert_same(table, again)
    # entry [i, j] is the step from individual i to individual j
    pair = model(tri[[2]], tri[[0]])
    for k in KEYS:
        assert torch.equal(pair[k][0], table[k][2, 0])
    # leading batch dims, and a permuted population reuses the same pairs
    perm = torch.tensor([2, 0, 1])
    batched = model.table(torch.stack([tri, tri[perm]]))
    assert batched.batch_size == torch.Size([2, 3, 3]) and model.misses == 9
    for k in KEYS:
        assert torch.equal(batched[k][1], table[k][perm][:, perm])
    stats = model.stats()
    assert stats["misses"] == 9 and stats["hits"] == model.hits and stats["cached_pairs"] == 9
    assert model.hit_rate == pytest.approx(model.hits / (model.hits + 9))
    model.close()


def test_models_with_the_same_config_share_the_process_cache(pop):
    config = RobotConfig(fall_tilt_deg=59.25)  # a digest no other test uses
    first = PostureTransitionModel(config, workers=1)
    src, dst = pop[[0, 0]], pop[[3, 4]]
    a = first(src, dst)
    assert first.misses == 2
    second = PostureTransitionModel(config, workers=1)
    b = second(src, dst)
    assert second.misses == 0 and second.hits == 2
    assert_same(a, b)
    private = PostureTransitionModel(config, workers=1, private_cache=True)
    assert len(private) == 0
    first.close(), second.close(), private.close()


# --------------------------------------------------------------------------- determinism


def test_pair_alone_equals_grouped_and_other_orders(reference):
    src, dst, ref = reference
    for i in (0, 6, 13, 19):  # each alone, in a fresh robot
        with PostureTransitionModel(workers=1, private_cache=True) as model:
            alone = model(src[i : i + 1], dst[i : i + 1])
        for k in KEYS:
            assert torch.equal(alone[k][0], ref[k][i]), (i, k)
    # reversed order, one robot whose history differs from the reference's
    with PostureTransitionModel(workers=1, private_cache=True) as model:
        rev = model(src.flip(0)[:10], dst.flip(0)[:10])
    for k in KEYS:
        assert torch.equal(rev[k], ref[k].flip(0)[:10]), k


def test_workers2_equals_in_process(reference):
    src, dst, ref = reference
    with PostureTransitionModel(workers=2, private_cache=True) as model:
        out = model(src, dst)
        assert model.misses == 20
        assert_same(out, ref)
        # a single source is split over both workers: still the same values
        one = PostureTransitionModel(workers=1, private_cache=True)
        model._store.clear()
        out2 = model(src[5:10], dst[5:10])
        for k in KEYS:
            assert torch.equal(out2[k], ref[k][5:10]), k
        one.close()


# --------------------------------------------------------------------------- persistence


def test_persistent_cache_reload_and_digest_dirs(tmp_path, reference):
    src, dst, ref = reference
    writer = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    out = writer(src[:3], dst[:3])
    digest_dir = tmp_path / RobotConfig().digest()
    assert writer.cache_dir == digest_dir.resolve()
    assert (digest_dir / "config.json").exists()
    assert len(shards(digest_dir)) == 1  # one shard per call, not one per pair
    assert writer(src[:3], dst[:3]) is not None and len(shards(digest_dir)) == 1  # nothing new: no shard
    writer.close()

    reader = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    assert len(reader) == 3
    again = reader(src[:3], dst[:3])
    assert reader.misses == 0 and reader.hits == 3
    assert_same(again, out)
    for k in KEYS:
        assert torch.equal(out[k], ref[k][:3])
    reader.close()

    other_cfg = RobotConfig(foot_friction=0.55)
    assert other_cfg.digest() != RobotConfig().digest()
    other = PostureTransitionModel(other_cfg, workers=1, cache_dir=tmp_path, private_cache=True)
    assert other.cache_dir == (tmp_path / other_cfg.digest()).resolve() and len(other) == 0
    other.close()


def test_a_measurement_stopped_midway_keeps_its_finished_chunks_on_disk(tmp_path, reference, monkeypatch):
    """A large query is written chunk by chunk (``FLUSH_EVERY_PAIRS``, cut only between source postures): a stop in
    its third chunk leaves the first two on disk, measured as a whole query measures them."""
    from envs.transitions import measured_model

    src, dst, ref = reference  # 4 sources x 5 destinations
    monkeypatch.setattr(measured_model, "FLUSH_EVERY_PAIRS", 5)
    writer = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    measure, calls = writer._measurer.measure, []

    def stopped_in_the_third(keys):
        calls.append(len(keys))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return measure(keys)

    monkeypatch.setattr(writer._measurer, "measure", stopped_in_the_third)
    with pytest.raises(KeyboardInterrupt):
        writer(src, dst)
    writer.close()
    assert calls == [5, 5, 5]  # one source a chunk
    reader = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    assert len(reader) == 10 and len(shards(tmp_path / RobotConfig().digest())) == 2
    kept = torch.isin(posture_index(src), torch.unique(posture_index(src))[:2])
    again = reader(src[kept], dst[kept])
    assert reader.misses == 0
    for k in KEYS:
        assert torch.equal(again[k], ref[k][kept]), k
    reader.close()


def test_concurrent_writers_never_clobber_and_reload_sees_them(tmp_path, pop):
    a = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    b = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    a(pop[[0]], pop[[1]])
    b(pop[[0]], pop[[2]])
    digest_dir = a.cache_dir
    names = [p.name for p in shards(digest_dir)]
    assert len(names) == 2 and len(set(names)) == 2
    assert not list(digest_dir.glob("*.tmp"))
    assert a.reload() == 1 and len(a) == 2  # a picks up b's shard
    c = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    assert len(c) == 2
    # a miss first rereads the directory: b finds a's new pair there instead of measuring it
    a(pop[[3]], pop[[4]])
    b(pop[[3]], pop[[4]])
    assert b.misses == 1 and b.hits == 1
    # a model whose memory was emptied gets every pair back from disk
    c._store.clear()
    assert len(c) == 0 and c.reload() == 3
    c(pop[[0, 0, 3]], pop[[1, 2, 4]])
    assert c.misses == 0
    for m in (a, b, c):
        m.close()


def test_corrupt_shards_are_reported_moved_aside_and_remeasured(tmp_path, pop, reference):
    src, dst, ref = reference
    writer = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    first = writer(src[:3], dst[:3])
    (shard_a,) = shards(writer.cache_dir)
    second = writer(src[5:8], dst[5:8])
    (shard_b,) = [p for p in shards(writer.cache_dir) if p != shard_a]
    writer.close()

    blob = shard_a.read_bytes()
    shard_a.write_bytes(blob[: len(blob) // 2])  # truncated
    blob = bytearray(shard_b.read_bytes())
    blob[-5] ^= 0x40  # one flipped bit in the payload
    shard_b.write_bytes(bytes(blob))

    with pytest.warns(RuntimeWarning) as record:
        reader = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    messages = [str(w.message) for w in record]
    assert any(shard_a.name in m and "truncated" in m for m in messages), messages
    assert any(shard_b.name in m and "checksum" in m for m in messages), messages
    assert not shard_a.exists() and not shard_b.exists()
    assert shard_a.with_name(shard_a.name + ".corrupt").exists()
    assert shard_b.with_name(shard_b.name + ".corrupt").exists()
    assert len(reader) == 0 and reader.stats()["corrupt_shards"] == 2

    out = reader(torch.cat([src[:3], src[5:8]]), torch.cat([dst[:3], dst[5:8]]))
    assert reader.misses == 6
    for k in KEYS:
        assert torch.equal(out[k], torch.cat([first[k], second[k]])), k
        assert torch.equal(out[k], torch.cat([ref[k][:3], ref[k][5:8]])), k
    reader.close()

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the re-measured shard is clean
        clean = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    assert len(clean) == 6
    clean.close()


def test_bad_magic_and_foreign_digest_are_rejected(tmp_path, pop):
    writer = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    writer(pop[[1]], pop[[2]])
    (shard,) = shards(writer.cache_dir)
    writer.close()
    blob = shard.read_bytes()
    assert blob.startswith(SHARD_MAGIC)

    other_cfg = RobotConfig(foot_friction=0.55)
    foreign_dir = tmp_path / other_cfg.digest()
    foreign_dir.mkdir()
    (foreign_dir / shard.name).write_bytes(blob)  # a shard of another config in the wrong place
    with pytest.warns(RuntimeWarning, match="digest"):
        other = PostureTransitionModel(other_cfg, workers=1, cache_dir=tmp_path, private_cache=True)
    assert len(other) == 0
    other.close()

    shard.write_bytes(b"NOTMAGIC" + blob[8:])
    with pytest.warns(RuntimeWarning, match="magic") as record:
        reader = PostureTransitionModel(workers=1, cache_dir=tmp_path, private_cache=True)
    assert shard.name in str(record[0].message)
    assert len(reader) == 0 and not shard.exists()
    reader.close()


# --------------------------------------------------------------------------- speed


# --------------------------------------------------------------------------- modules and compatibility


def test_every_import_of_the_old_single_module_still_works():
    from envs.transitions.measured_model import SHARD_MAGIC as magic, SHARD_VERSION, _measure_group  # noqa: F401

    assert magic == b"QDSTRANS" and SHARD_VERSION == 1
    assert _measure_group is measure_group
    assert PostureTransitionModel.kind == "physics"


# A shard written by the code before the split (one module, envs/transitions/measured_model.py at 2e2d343):
# two synthetic records for config digest c288238382ddd32f.
OLD_SHARD_HEX = (
    "5144535452414e530100000063323838323338333832646464333266020000000000000063fe3464b146a81c111da17b"
    "4bb6540806335dfff26f4a5a5f74f4360bdaf8ed050000000000000007000000000000007b14ae47e17a843f7b14ae47"
    "e17a94bf333333333333d33f012300ffffff00000000000000000000000000fca9f1d24d6250bffca9f1d24d62303f00"
    "0000000000c0bf020c00"
)


def test_shards_written_before_the_split_load_and_are_written_byte_for_byte(tmp_path):
    old = bytes.fromhex(OLD_SHARD_HEX)
    file = tmp_path / "pairs-old.shard"
    file.write_bytes(old)
    rec = read_shard(file, "c288238382ddd32f")
    assert rec["src"].tolist() == [5, 4**12 - 1] and rec["dst"].tolist() == [7, 0]
    assert rec["delta"].tolist() == [[0.01, -0.02, 0.3], [-1e-3, 2.5e-4, -0.125]]
    assert rec["flags"].tolist() == [1, 2] and rec["substeps"].tolist() == [35, 12]
    again = np.zeros(2, dtype=SHARD_RECORD)
    for name in SHARD_RECORD.names:
        again[name] = rec[name]
    assert encode_shard(again, "c288238382ddd32f") == old


def test_plan_covers_every_pair_once_and_splits_only_when_workers_would_idle():
    cost = dict(settle_cost=240 + SETTLE_OVERHEAD_SUBSTEPS, pair_cost=35 + PAIR_OVERHEAD_SUBSTEPS)
    groups = [(3, np.arange(20)), (9, np.arange(100, 103))]

    def covered(pieces):
        return sorted((s, int(d)) for s, part in pieces for d in part)

    expected = sorted((s, int(d)) for s, ds in groups for d in ds)
    one = plan_pieces(groups, 1, **cost)  # one worker: cutting only adds settles
    assert covered(one) == expected and len(one) == 2
    four = plan_pieces(groups, 4, **cost)  # four workers, two sources: the long source is cut
    assert covered(four) == expected and len(four) > 2
    assert all(len(part) >= MIN_PIECE_PAIRS for s, part in four if s == 3)
    assert [len(p) for _, p in four] == sorted((len(p) for _, p in four), reverse=True)  # longest first
    many = [(s, np.arange(5)) for s in range(8)]  # more sources than workers: none is cut
    assert len(plan_pieces(many, 2, **cost)) == 8


def test_default_measures_in_this_process(pop):
    before = set(multiprocessing.active_children())
    with PostureTransitionModel(private_cache=True) as model:
        assert model.workers == 1
        model(pop[[0]], pop[[2]])
        assert model.misses == 1
        assert set(multiprocessing.active_children()) <= before  # no worker process was started


@pytest.mark.parametrize("source, guarded", [
    ("model(a, b)", False),
    ("for i in range(2):\n    model(a, b)", False),
    ("if __name__ == '__main__':\n    model(a, b)", True),
    ("if '__main__' == __name__:\n    main()", True),
    ("try:\n    if __name__ == \"__main__\":\n        model(a, b)\nfinally:\n    pass", True),
    ("if __name__ == '__main__':\n    pass\nelse:\n    model(a, b)", False),
    ("if __name__ != '__main__':\n    model(a, b)", False),
])
def test_main_guard_is_recognised(source, guarded):
    tree = ast.parse(source)
    line = next(n.lineno for n in ast.walk(tree) if isinstance(n, ast.Call))
    assert _guarded(tree.body, line) is guarded


def run_script(tmp_path: Path, code: str) -> subprocess.CompletedProcess:
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(code))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, str(script)], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=300)


@pytest.mark.slow
def test_a_plain_script_needs_no_main_guard(tmp_path):
    """The issue's snippet, unguarded, as a script: it used to die with BrokenProcessPool."""
    done = run_script(tmp_path, """
        from envs import PostureModelEnv, PostureTransitionModel
        env = PostureModelEnv(8, model=PostureTransitionModel(), target="moving")
        print(env.rollout(2)["next", "reward"].shape)
    """)
    assert done.returncode == 0, done.stderr
    assert "torch.Size([8, 2, 1])" in done.stdout


@pytest.mark.slow
def test_workers_from_an_unguarded_script_fail_at_once_saying_what_to_do(tmp_path):
    done = run_script(tmp_path, """
        import torch
        from envs import PostureTransitionModel
        genes = torch.zeros(2, 12, dtype=torch.int64)
        model = PostureTransitionModel(workers=2, private_cache=True)
        model(genes[[0]], genes[[1]])
    """)
    assert done.returncode != 0
    assert "BrokenProcessPool" not in done.stderr
    assert "script.py" in done.stderr and "line 6" in done.stderr, done.stderr
    assert 'if __name__ == "__main__":' in done.stderr and "workers=1" in done.stderr


def _ignores_sigint(pid: int) -> bool:
    """From ``/proc/<pid>/status``: whether the process ignores SIGINT (bit 2 - 1 of the SigIgn mask)."""
    import signal

    with open(f"/proc/{pid}/status") as f:
        mask = next(int(line.split()[1], 16) for line in f if line.startswith("SigIgn:"))
    return bool(mask >> (signal.SIGINT - 1) & 1)


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="reads the signal masks from /proc")
def test_start_returns_once_every_worker_has_started_and_ignores_ctrl_c():
    """A Ctrl-C right after ``start()`` must find every worker past its initializer, else the one still
    starting dies of it and breaks the pool (the ctrl-c test below failed so under load): ``start()`` waits for
    an answer from each of the ``workers`` processes, and each of them ignores SIGINT."""
    from envs.transitions.measurement import TransitionMeasurer

    measurer = TransitionMeasurer(RobotConfig(), workers=3)
    try:
        measurer.start()
        pids = measurer.worker_pids
        assert len(pids) == 3 and os.getpid() not in pids
        assert all(_ignores_sigint(pid) for pid in pids)
    finally:
        measurer.close()
    assert measurer.worker_pids == frozenset()


@pytest.mark.slow
def test_ctrl_c_to_the_process_group_leaves_the_measurement_workers_running(tmp_path):
    """Ctrl-C reaches every process of the foreground group. The recipes turn it into "stop at the
    next checkpoint", so the workers must ignore it and finish what the parent asks for (else the
    pool breaks and the run ends in a traceback instead of a checkpoint)."""
    import os
    import signal
    import subprocess
    import sys

    script = f"""
import signal, sys, torch
if __name__ == "__main__":
    stopped = []
    signal.signal(signal.SIGINT, lambda *a: stopped.append(1))
    from envs import PostureTransitionModel
    model = PostureTransitionModel(workers=2, private_cache=True, cache_dir={str(tmp_path)!r})
    model.start()
    print("ready", flush=True)
    sys.stdin.readline()  # the test sends SIGINT to the group, then a line
    table = model.table(torch.randint(0, 4, (4, 12), generator=torch.Generator().manual_seed(0)))
    print("measured", model.misses, "stopped", len(stopped), flush=True)
    model.close()
"""
    proc = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        while (line := proc.stdout.readline()) and line.strip() != "ready":  # PyBullet prints argv[0]=
            pass
        assert line.strip() == "ready", proc.stderr.read()[-2000:]
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate("go\n", timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]
    assert "measured 16 stopped 1" in out, (out, err[-2000:])
