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
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


def sha256_of(path: Path, chunk: int = 1 << 20) -> str:
    import hashlib

    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


@dataclass
class Verified:
    """What :func:`verify` found about one file: ``ok``, and a one-line ``problem`` when not."""

    name: str
    path: Path | None
    ok: bool
    problem: str = ""
    size_bytes: int = 0


def verify(name: str, path: str | os.PathLike[str] | None = None,
           loader: Callable[[Path], Any] | None = None) -> Verified:
    """Check the file of model ``name`` (``path``, else the one :func:`locate` finds): its size and
    sha256 against the registry and, given a ``loader`` (``registry.model_loader``), that it loads."""
    entry = known(name)
    try:
        found = locate(name, path)
    except ModelFileError as exc:
        return Verified(name, Path(path) if path else None, False, str(exc))
    size = found.stat().st_size
    if size != entry.size_bytes:
        return Verified(name, found, False, f"'{found}' has {size:,} bytes, expected {entry.size_bytes:,} "
                        "(truncated or another file)", size)
    digest = sha256_of(found)
    if digest != entry.sha256:
        return Verified(name, found, False, f"'{found}' has sha256 {digest[:16]}…, expected {entry.sha256[:16]}… "
                        "(corrupt or another file)", size)
    if loader is not None:
        try:
            loader(found)
        except ModelFileError as exc:
            return Verified(name, found, False, str(exc), size)
    return Verified(name, found, True, "", size)


def fetch(name: str, folder: Path | None = None, progress: bool = True, timeout_s: float = 30.0) -> Path:
    """Download model ``name`` from its upstream URL into ``folder`` (default: the cache folder),
    check its sha256 and move it into place atomically. Returns the file's path."""
    import tempfile
    import urllib.error
    import urllib.request

    entry = known(name)
    folder = Path(folder) if folder else cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / entry.file_name
    fd, tmp_name = tempfile.mkstemp(prefix=f".{entry.file_name}.", suffix=".part", dir=folder)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as out:
            try:
                response = urllib.request.urlopen(entry.url, timeout=timeout_s)  # noqa: S310 (a fixed https URL)
            except (urllib.error.URLError, OSError) as exc:
                reason = getattr(exc, "reason", exc)
                raise ModelFileError(
                    f"cannot download model '{name}' from {entry.url} ({reason}); download it yourself and put "
                    f"{entry.file_name} into {folder} (or into $DAAAM_MODEL_DIR)") from None
            with response:
                total = int(response.headers.get("Content-Length") or entry.size_bytes)
                _copy_with_progress(response, out, total, f"{name} ({entry.file_name})", progress)
        digest = sha256_of(tmp)
        if digest != entry.sha256:
            raise ModelFileError(f"download of model '{name}' from {entry.url} has sha256 {digest[:16]}…, expected "
                                 f"{entry.sha256[:16]}…; nothing was written to {folder}")
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


def _copy_with_progress(src: Any, dst: Any, total: int, label: str, progress: bool, chunk: int = 1 << 16) -> None:
    """Copy a response into a file, with a progress bar on stderr when it is a terminal."""
    from rich.console import Console
    from rich.progress import BarColumn, DownloadColumn, Progress, TextColumn, TransferSpeedColumn

    console = Console(stderr=True)
    if not progress or not console.is_terminal:
        while block := src.read(chunk):
            dst.write(block)
        return
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), DownloadColumn(), TransferSpeedColumn(),
                  console=console, transient=True) as bar:
        task = bar.add_task(label, total=total)
        while block := src.read(chunk):
            dst.write(block)
            bar.advance(task, len(block))
