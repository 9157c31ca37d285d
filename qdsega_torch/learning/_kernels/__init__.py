"""Small C kernels, compiled at first use with the system C compiler and loaded with ctypes.

No torch headers are involved (that would make the first build take a minute): the kernels
are plain C99 on raw pointers (``tensor.data_ptr()`` of contiguous CPU tensors).

The shared library is cached in ``$QDSEGA_CACHE`` (if set), else
``$XDG_CACHE_HOME/qdsega_torch``, else ``~/.cache/qdsega_torch``, under a name keyed by a hash
of the source, the compiler (path and version) and the flags. It is compiled to a temporary
file in that directory and moved into place with :func:`os.replace`, so concurrent processes
(e.g. parallel workers starting at once) may all compile, and each loads a complete file.
If the cache directory is not writable, a per-process temporary directory is used.

:func:`load_library` builds the kernels shipped here by name; code outside the library (the
benchmarks) builds its own C files the same way by passing ``source=``.

Environment:

* ``CC``: the compiler to use (default: the first of ``cc``, ``gcc``, ``clang`` on ``PATH``).
* ``QDSEGA_CACHE``: the cache directory.
* ``QDSEGA_NO_KERNELS=1``: pretend no compiler works (forces the reference paths).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

__all__ = ["KernelUnavailable", "cache_dir", "find_compiler", "load_library", "source_path"]

FLAGS = ("-O3", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-fPIC", "-shared", "-pthread")
"""Compiler flags. ``-ffp-contract=off`` (no fused multiply-add) and no ``-ffast-math`` keep the
arithmetic the same, operation by operation, as the torch reference. No ``-march=native``: the
cache may be shared between machines (network home directories)."""
LIBS = ("-lm",)

_lock = threading.Lock()
_loaded: dict[str, ctypes.CDLL] = {}
_failed: dict[str, str] = {}


class KernelUnavailable(RuntimeError):
    """No working C compiler, or the kernel failed to build or load."""


def source_path(name: str) -> Path:
    """Path of the kernel source ``<name>.c`` shipped in this package."""
    return Path(__file__).with_name(f"{name}.c")


def cache_dir() -> Path:
    """Directory for the compiled kernels (see the module docstring)."""
    env = os.environ.get("QDSEGA_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "qdsega_torch"


def find_compiler() -> str | None:
    """The C compiler to use, or ``None``."""
    env = os.environ.get("CC")
    if env:
        return shutil.which(env) or (env if os.path.isfile(env) else None)
    for cand in ("cc", "gcc", "clang"):
        path = shutil.which(cand)
        if path:
            return path
    return None


def _compiler_id(compiler: str) -> str:
    try:
        out = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30)
        return (out.stdout or out.stderr).splitlines()[0] if (out.stdout or out.stderr) else ""
    except (OSError, subprocess.SubprocessError):
        return ""


class _CacheNotWritable(KernelUnavailable):
    pass


def _compile(compiler: str, src: Path, dest: Path) -> None:
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{dest.stem}-", suffix=".so.tmp", dir=dest.parent)
        os.close(fd)
    except OSError as exc:
        raise _CacheNotWritable(f"cannot write to the kernel cache {dest.parent}: {exc}") from exc
    try:
        cmd = [compiler, *FLAGS, str(src), "-o", tmp, *LIBS]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            raise KernelUnavailable(
                f"compiling {src.name} failed ({' '.join(cmd)}):\n{proc.stderr.strip()[-2000:]}"
            )
        os.chmod(tmp, 0o755)
        os.replace(tmp, dest)
    except (OSError, subprocess.SubprocessError) as exc:
        raise KernelUnavailable(f"compiling {src.name} failed: {exc}") from exc
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def library_path(name: str, compiler: str, source: Path | None = None) -> tuple[Path, str]:
    """``(cached path, hash key)`` of kernel ``name`` (from ``source``, default
    :func:`source_path`) built by ``compiler``."""
    src = source_path(name) if source is None else Path(source)
    h = hashlib.sha256()
    h.update(src.read_bytes())
    for part in (compiler, _compiler_id(compiler), *FLAGS, *LIBS, platform.machine(), sys.platform):
        h.update(b"\0" + part.encode())
    key = h.hexdigest()[:20]
    return cache_dir() / f"{name}-{key}.so", key


def load_library(name: str, source: Path | None = None) -> ctypes.CDLL:
    """Compile (once per cache) and load kernel ``name``, from ``source`` (a C file; default:
    ``<name>.c`` shipped in this package); raises :class:`KernelUnavailable`."""
    src = source_path(name) if source is None else Path(source)
    key = str(src)
    with _lock:
        if key in _loaded:
            return _loaded[key]
        if key in _failed:
            raise KernelUnavailable(_failed[key])
        try:
            lib = _build_and_load(name, src)
        except KernelUnavailable as exc:
            _failed[key] = str(exc)
            raise
        _loaded[key] = lib
        return lib


def _build_and_load(name: str, src: Path) -> ctypes.CDLL:
    if os.environ.get("QDSEGA_NO_KERNELS", "") not in ("", "0"):
        raise KernelUnavailable("disabled by QDSEGA_NO_KERNELS")
    if not src.is_file():
        raise KernelUnavailable(f"kernel source {src} is missing (package data not installed?)")
    compiler = find_compiler()
    if compiler is None:
        raise KernelUnavailable("no C compiler found (set CC, or install cc/gcc/clang)")
    path, _ = library_path(name, compiler, src)
    if not path.is_file():
        try:
            _compile(compiler, src, path)
        except _CacheNotWritable:
            path = Path(tempfile.mkdtemp(prefix="qdsega_kernels-")) / path.name
            _compile(compiler, src, path)
    try:
        return ctypes.CDLL(str(path))
    except OSError:
        # a broken cache entry (e.g. from an interrupted, non-atomic copy): rebuild once
        try:
            _compile(compiler, src, path)
            return ctypes.CDLL(str(path))
        except (OSError, KernelUnavailable) as exc:
            raise KernelUnavailable(f"loading {path} failed: {exc}") from exc
