"""Mutation testing of the core modules with mutmut (not run in CI; see docs/testing.md).

Usage (from the repository root; ``scripts/mutation.sh`` runs this with the project's venv)::

    scripts/mutation.sh                      # all modules of MODULES
    scripts/mutation.sh operators fitness    # some of them
    scripts/mutation.sh --json out.json ga   # also write the summary there

Each module is mutated alone, in its own scratch copy ``.mutation/<module>/`` (git-ignored) of
``qdsega_torch/``, ``envs/`` and ``tests/`` as they are in the working tree, with a
``[tool.mutmut]`` section made from the repository's (``pyproject.toml``) plus the module's own
``only_mutate`` and test selection: only the fast tests that exercise the module run, one mutant
at a time (``--max-children 1``, ``OMP_NUM_THREADS=1``). ``MODULES`` says which tests those are
and, for a module too big to mutate whole in minutes, which functions (mutmut name globs).

Per module it prints and records killed / survived / timeout / no tests / total and the score
``(killed + timeout) / (total - skipped)`` (a mutant no test reaches counts as surviving), and
keeps the surviving mutants' names and diffs in ``.mutation/<module>/survivors.txt``.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = ROOT / ".mutation"

# module name -> (source file, test files (globs, from the repo root), extra pytest args,
#                 mutant-name globs to run (None: every mutant of the file))
MODULES: dict[str, tuple[str, list[str], list[str], list[str] | None]] = {
    "operators": ("qdsega_torch/ga/operators.py", ["tests/test_operators*.py"], [], None),
    "ga": ("qdsega_torch/ga/generation.py", ["tests/test_ga.py", "tests/test_ga_properties.py"], [], None),
    "fitness": ("qdsega_torch/ga/fitness.py", ["tests/test_fitness*.py"], [], None),
    # test_qdsega's fast tests run Q-learning on the quasi-static model: seconds per mutant, and
    # the file has 613 mutants. A sample: one generation (QDSEGA.step, with the Q-table carry-over),
    # the best-controller survival rule, the start individual and the per-experiment seeding.
    "qdsega": ("qdsega_torch/qdsega.py", ["tests/test_qdsega*.py"], ["-m", "not slow"],
               [f"qdsega_torch.qdsega.{f}__mutmut_*" for f in ("xǁQDSEGAǁstep", "xǁQDSEGAǁ_keep_best",
                                                             "x_start_individual", "x_experiment_generators")]),
    "task": ("envs/task.py", ["tests/test_task*.py"], [], None),
    "checkpoint": ("qdsega_torch/runs/checkpoint.py", ["tests/test_checkpoint*.py"], [], None),
}

COPY = ["qdsega_torch", "envs", "tests"]


def _files(patterns: list[str]) -> list[str]:
    out: list[str] = []
    for pattern in patterns:
        for path in sorted(glob.glob(pattern, root_dir=ROOT)):
            if path not in out and path.endswith(".py"):
                out.append(path)
    return out


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(value)


def _prepare(name: str, tests: list[str], extra: list[str]) -> Path:
    source = MODULES[name][0]
    work = WORK / name
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    # the working tree's files (tracked and untracked, not ignored): what a commit would hold
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", *COPY],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout.split()
    for rel in listed:
        if not (ROOT / rel).is_file():
            continue  # deleted in the working tree
        (work / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, work / rel)
    base = tomllib.loads((ROOT / "pyproject.toml").read_text())
    settings = dict(base.get("tool", {}).get("mutmut", {}))
    settings["source_paths"] = ["qdsega_torch", "envs"]
    settings["only_mutate"] = [source]
    settings["pytest_add_cli_args_test_selection"] = tests
    settings["pytest_add_cli_args"] = list(settings.get("pytest_add_cli_args", [])) + extra
    pytest_opts = base.get("tool", {}).get("pytest", {}).get("ini_options", {})
    lines = ["[tool.mutmut]"] + [f"{k} = {_toml_value(v)}" for k, v in settings.items()]
    lines += ["", "[tool.pytest.ini_options]"] + [f"{k} = {_toml_value(v)}" for k, v in pytest_opts.items()]
    (work / "pyproject.toml").write_text("\n".join(lines) + "\n")
    return work


def _mutmut(work: Path, *args: str, capture: bool = False) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    # One thread per process: the machine is shared, and torch's thread pool must not exist
    # when mutmut forks a worker per mutant.
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONHASHSEED="0")
    env.pop("PYTHONPATH", None)  # mutmut puts its mutated copy first on sys.path itself
    return subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=work, env=env, text=True,
                          capture_output=capture)


def _sha256(path: Path) -> str:
    import hashlib
    return hashlib.sha256(path.read_bytes()).hexdigest()


def run_module(name: str, previous: dict | None = None, collect: bool = False) -> dict:
    source, patterns, extra, only = MODULES[name]
    tests = _files(patterns)
    record = {"module": name, "source": source, "source_sha256": _sha256(ROOT / source), "tests": tests,
              "pytest_args": extra, "mutants": only or "all"}
    if previous is not None and previous.get("source_sha256") == record["source_sha256"] and previous.get("total"):
        # the source is unchanged and tests were only added: a killed mutant stays killed, so
        # rerun only the previous survivors and add the previous kills
        record["rechecked"] = f"the {len(previous['survivors'])} survivors of the previous run"
        if not previous["survivors"]:
            record.update({k: previous[k] for k in ("killed", "survived", "timeout", "no_tests", "suspicious",
                                                     "total", "score")}, survivors=[])
            return record
        only = previous["survivors"]
    if not tests:
        from mutmut.mutation.file_mutation import mutate_file_contents  # count them, run nothing
        total = len(mutate_file_contents(source, (ROOT / source).read_text()).mutant_names)
        print(f"[{name}] no tests match {patterns}: all {total} mutants survive (not run)")
        record.update(killed=0, survived=0, timeout=0, no_tests=total, suspicious=0, total=total, score=0.0,
                      survivors=[], note=f"no test file matches {patterns}")
        return record
    if collect:  # the results of an earlier (e.g. interrupted multi-module) run, as they are
        work = WORK / name
        if not (work / "mutants").is_dir():
            sys.exit(f"[{name}] nothing to collect in {work}")
    else:
        work = _prepare(name, tests, extra)
        print(f"[{name}] mutating {source} with {' '.join(tests)} {' '.join(extra)}", flush=True)
        proc = _mutmut(work, "run", "--max-children", "1", *(only or []), capture=True)
        (work / "run.log").write_text(proc.stdout + proc.stderr)
        if proc.returncode != 0:
            sys.exit(f"[{name}] mutmut run failed ({proc.returncode}); see {work / 'run.log'}")
    _mutmut(work, "export-cicd-stats", capture=True)
    stats = json.loads((work / "mutants" / "mutmut-cicd-stats.json").read_text())
    results = _mutmut(work, "results", "--all", "true", capture=True).stdout
    rows = [line.strip().rsplit(": ", 1) for line in results.splitlines() if ": " in line]
    if only:  # mutmut counts the mutants it did not run as "not checked"; keep the selection
        import fnmatch
        rows = [r for r in rows if any(fnmatch.fnmatch(r[0], pat) for pat in only)]
        stats = {k: 0 for k in stats}
        for _, status in rows:
            key = {"no tests": "no_tests", "timeout": "timeout", "killed": "killed", "survived": "survived",
                   "suspicious": "suspicious", "skipped": "skipped", "segfault": "segfault"}.get(status)
            if key:
                stats[key] += 1
        stats["total"] = len(rows)
    if "rechecked" in record:
        stats["killed"] += previous["killed"]
        stats["timeout"] += previous["timeout"]
        stats["total"] = previous["total"]
    survivors = [r[0] for r in rows if r[1] in ("survived", "no tests")]
    # the diffs of all survivors from one process (``mutmut show`` once per mutant takes ~1 s each)
    show = ("import sys\nfrom mutmut.__main__ import find_mutant, get_diff_for_mutant, status_by_exit_code\n"
            "for name in sys.argv[1:]:\n    m = find_mutant(name)\n"
            "    print(f'# {name}: {status_by_exit_code[m.exit_code_by_key[name]]}')\n"
            "    print(get_diff_for_mutant(name, path=m.path))\n")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env.pop("PYTHONPATH", None)
    diffs = subprocess.run([sys.executable, "-c", show, *survivors], cwd=work, env=env, text=True,
                           capture_output=True)
    (work / "survivors.txt").write_text(diffs.stdout + diffs.stderr)
    detected = stats["killed"] + stats["timeout"] + stats.get("segfault", 0)
    counted = stats["total"] - stats.get("skipped", 0)
    score = round(100.0 * detected / counted, 1) if counted else 0.0
    record.update({k: stats.get(k, 0) for k in ("killed", "survived", "timeout", "no_tests", "suspicious", "total")})
    record["score"] = score
    record["survivors"] = survivors
    print(f"[{name}] killed {stats['killed']}  survived {stats['survived']}  timeout {stats['timeout']}  "
          f"no tests {stats['no_tests']}  total {stats['total']}  score {score}%  "
          f"(survivors: {work / 'survivors.txt'})", flush=True)
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("modules", nargs="*", metavar="module", help=f"some of {', '.join(MODULES)} (default: all)")
    parser.add_argument("--json", type=Path, help="also write the per-module summary to this file")
    parser.add_argument("--collect", action="store_true",
                        help="run nothing: summarise the results already in .mutation/<module>/")
    parser.add_argument("--recheck", type=Path, metavar="JSON",
                        help="a previous --json summary: for each module whose source is unchanged, run only "
                             "its survivors (after adding tests) and count its kills as they were")
    args = parser.parse_args()
    names = args.modules or list(MODULES)
    unknown = [n for n in names if n not in MODULES]
    if unknown:
        parser.error(f"unknown module(s) {', '.join(unknown)}; choose from {', '.join(MODULES)}")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", *COPY], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip())
    previous = json.loads(args.recheck.read_text())["modules"] if args.recheck else {}
    records = [run_module(name, previous.get(name), args.collect) for name in names]
    print()
    print(f"{'module':<12}{'killed':>8}{'survived':>10}{'timeout':>9}{'no tests':>10}{'total':>7}{'score':>8}")
    for r in records:
        print(f"{r['module']:<12}{r['killed']!s:>8}{r['survived']!s:>10}{r['timeout']!s:>9}{r['no_tests']!s:>10}"
              f"{r['total']!s:>7}{r['score']:>7}%")
    if args.json:
        import mutmut
        summary = {"commit": commit + ("+dirty" if dirty else ""), "tool": f"mutmut {mutmut.__version__}",
                   "command": "scripts/mutation.sh " + (f"--recheck {args.recheck} " if args.recheck else "")
                   + " ".join(names),
                   "score": "(killed + timeout) / (total - skipped); no-tests mutants count as surviving",
                   "modules": {r.pop("module"): r for r in records}}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=1) + "\n")
        print(f"summary: {args.json}")


if __name__ == "__main__":
    main()
