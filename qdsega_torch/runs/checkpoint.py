"""Checkpoints that survive a kill: atomic writes, verified reads, clear refusals.

A checkpoint file holds a small JSON header line (format, version, the run's config
fingerprint, the payload's sha256 and size) followed by a ``torch.save`` payload. It is
written to a temporary file in the same folder, fsynced and renamed over the old one, so the
previous checkpoint stays valid until the new one is complete. Reading checks everything and
raises :class:`CheckpointError` naming the file and the mismatch; nothing is ever silently
ignored or overwritten.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any

import torch

from envs.util.atomic_write import atomic_write_bytes

FORMAT = "qdsega-torch-checkpoint"
VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used (corrupt, truncated, other version or config)."""


def fingerprint(config: dict) -> str:
    """Stable hash of a JSON-able config dict (what a checkpoint must match to be resumed)."""
    blob = json.dumps(config, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:20]


def save_checkpoint(path: str | os.PathLike, state: dict[str, Any], *, config_fingerprint: str) -> None:
    buffer = io.BytesIO()
    torch.save(state, buffer)
    payload = buffer.getvalue()
    header = {
        "format": FORMAT, "version": VERSION, "config": config_fingerprint,
        "sha256": hashlib.sha256(payload).hexdigest(), "size": len(payload),
    }
    atomic_write_bytes(Path(path), json.dumps(header).encode() + b"\n" + payload)


def load_checkpoint(path: str | os.PathLike, *, config_fingerprint: str | None) -> dict[str, Any]:
    """Read and verify a checkpoint; ``config_fingerprint=None`` skips the config check."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise CheckpointError(f"{path}: cannot read checkpoint ({exc})") from exc
    head, sep, payload = raw.partition(b"\n")
    try:
        header = json.loads(head.decode()) if sep else None
    except (UnicodeDecodeError, json.JSONDecodeError):
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a qdsega-torch checkpoint (bad or missing header)")
    if header.get("version") != VERSION:
        raise CheckpointError(f"{path}: checkpoint version {header.get('version')}, this qdsega-torch reads {VERSION}")
    if len(payload) != header.get("size") or hashlib.sha256(payload).hexdigest() != header.get("sha256"):
        raise CheckpointError(
            f"{path}: checkpoint is truncated or corrupt ({len(payload)} payload bytes, header says "
            f"{header.get('size')}; checksum {'mismatch' if len(payload) == header.get('size') else 'not checked'})"
        )
    if config_fingerprint is not None and header.get("config") != config_fingerprint:
        raise CheckpointError(
            f"{path}: checkpoint was written by a run with another config (fingerprint {header.get('config')}, "
            f"this run {config_fingerprint}); resume with the same options, or start a new --out"
        )
    try:
        return torch.load(io.BytesIO(payload), weights_only=False)
    except Exception as exc:  # pragma: no cover - checksum passed, so only a torch incompatibility
        raise CheckpointError(f"{path}: checkpoint payload cannot be loaded ({exc})") from exc
