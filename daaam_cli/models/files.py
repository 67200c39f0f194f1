"""Model weights files: the known ones, where daaam looks for them, fetching and checking them.

Weights are never part of the package or the repository. A file is found, in this order:

1. an explicit path in the config (``...model_path``);
2. ``$DAAAM_MODEL_DIR/<file name>``;
3. the user cache folder: ``$XDG_CACHE_HOME/daaam/models`` or ``~/.cache/daaam/models``.

``daaam models fetch NAME`` downloads a known file from its upstream release into the cache
folder (checking its sha256, writing atomically).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from daaam_cli.errors import ConfigError, ModelFileError, ModelMissingError


@dataclass(frozen=True)
class ModelFile:
    """One known weights file."""

    name: str
    file_name: str
    url: str
    sha256: str
    size_bytes: int
    licence: str
    purpose: str
    kind: str  # how it loads: "onnx"


MODEL_FILES: dict[str, ModelFile] = {m.name: m for m in (
    ModelFile(
        name="yolox-nano",
        file_name="yolox_nano.onnx",
        url="https://github.com/Megvii-BaseDetection/YOLOX/releases/download/0.1.1rc0/yolox_nano.onnx",
        sha256="d39bee73564e338080378b0ad567fbb40e818b55bbfaf971de82a0267ed16b8a",
        size_bytes=3_713_911,
        licence="Apache-2.0 (YOLOX, Megvii)",
        purpose="COCO-80 object detector (416x416, cv2.dnn): object classes in describe and map",
        kind="onnx",
    ),
)}
"""Known weights by name."""


def known(name: str) -> ModelFile:
    """The registry entry ``name``; an unknown name is a ConfigError listing the known ones."""
    import difflib

    if name not in MODEL_FILES:
        close = difflib.get_close_matches(name, list(MODEL_FILES), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ConfigError(f"unknown model '{name}'; known: {', '.join(MODEL_FILES)}{hint}")
    return MODEL_FILES[name]


def cache_dir() -> Path:
    """The user cache folder of model files (``$XDG_CACHE_HOME/daaam/models``, ``~/.cache/daaam/models``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "daaam" / "models"


def search_dirs() -> list[Path]:
    """Folders searched for a model file, in order."""
    dirs = []
    if os.environ.get("DAAAM_MODEL_DIR"):
        dirs.append(Path(os.environ["DAAAM_MODEL_DIR"]))
    dirs.append(cache_dir())
    return dirs


def locate(name: str, explicit_path: str | os.PathLike[str] | None = None) -> Path:
    """The file of model ``name``: ``explicit_path`` if given (it must exist), else the first hit
    of :func:`search_dirs`. Raises :class:`ModelMissingError` (not found by lookup) or
    :class:`ModelFileError` (an explicit path that does not exist)."""
    if explicit_path:
        path = Path(explicit_path).expanduser()
        if not path.is_file():
            raise ModelFileError(f"model file '{path}' does not exist")
        return path
    entry = known(name)
    for folder in search_dirs():
        candidate = folder / entry.file_name
        if candidate.is_file():
            return candidate
    where = ", ".join(str(d) for d in search_dirs())
    raise ModelMissingError(
        f"model '{name}' ({entry.file_name}) not found in {where}; get it with: daaam models fetch {name}")
