"""Helpers every config dataclass and stage uses: field docs and the config hash.

This module imports nothing of the package, so any layer can use it without forming an
import circle with the loader (:mod:`daaam_cli.configuration`), which composes every
stage's config.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any


def doc(text: str) -> dict[str, str]:
    """Field metadata holding the field's documentation (shown by ``daaam config``)."""
    return {"doc": text}


def to_dict(cfg: Any) -> dict[str, Any]:
    """The config as plain JSON/YAML-able data."""
    return dataclasses.asdict(cfg)


def config_hash(section: Any) -> str:
    """A short stable hash of a config (or a section of one)."""
    data = dataclasses.asdict(section) if dataclasses.is_dataclass(section) else section
    blob = json.dumps(data, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]
