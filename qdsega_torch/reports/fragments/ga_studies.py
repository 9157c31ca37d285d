"""Generated blocks: ga_studies (see qdsega_torch.reports)."""

from __future__ import annotations

from ..registry import fragment  # noqa: F401
