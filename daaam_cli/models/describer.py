"""Localized captioning: the :class:`Describer` protocol, its registry and the batching queue.

A describer turns (full frame, fragment mask) pairs into one description each. Backends:

* ``attributes`` (default, CPU, no model): colour, size, shape, height and support from
  pixels and 3D — :mod:`daaam_cli.models.attribute_describer`.
* ``dam``: NVlabs Describe Anything from a local checkpoint — :mod:`daaam_cli.models.dam_describer`.
* ``hf``: any local transformers image-text-to-text model — :mod:`daaam_cli.models.hf_describer`.
* ``openai``: an OpenAI-compatible vision chat endpoint — :mod:`daaam_cli.models.openai_describer`.

The backends are named in :mod:`daaam_cli.models.registry` (``make_describer``), which imports a
backend module (and its heavy libraries) only when it is built; this module imports none.

:class:`DescribeQueue` accumulates pending items and sends them to the model in batches
(describe once ``min_pending`` are waiting, at most ``max_batch`` per model call; the
authors use 32 and 64) and hands results back in submission order, so the batch stage and
the realtime runner share one batching policy.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from daaam_cli.models.config import DescriberConfig


@dataclass
class DescribeItem:
    """One fragment observation to describe.

    ``image``: (H, W, 3) uint8 RGB, the full frame. ``mask``: (H, W) bool, the fragment.
    Optional 3D context, world frame with z up, metres:

    * ``size_xyz_m``: (3,) extent of the fragment along the world axes (``[2]`` is the height).
    * ``height_above_floor_m``: height of the fragment's lowest point above the floor.
    * ``centroid_xyz``: (3,) centre of the fragment.
    * ``support``: what it stands on, e.g. ``"the table"`` or ``"floor"`` (None: unknown).
    * ``nearby``: names of nearby objects, nearest first, e.g. ``["the sofa"]``.
    * ``kind``: ``"object"`` (a fragment) or ``"floor"`` (the floor patch of a place).
    * ``class_name``: what a detector says it is (a COCO name such as ``"cup"``), or None.
    """

    image: np.ndarray
    mask: np.ndarray
    size_xyz_m: np.ndarray | None = None
    height_above_floor_m: float | None = None
    centroid_xyz: np.ndarray | None = None
    support: str | None = None
    nearby: list[str] = field(default_factory=list)
    kind: str = "object"
    class_name: str | None = None

    def __post_init__(self) -> None:
        if self.image.ndim != 3 or self.image.shape[2] != 3:
            raise ValueError(f"DescribeItem.image: expected (H, W, 3) RGB, found shape {self.image.shape}")
        if self.mask.shape != self.image.shape[:2]:
            raise ValueError(
                f"DescribeItem.mask: expected shape {self.image.shape[:2]} (the image's), found {self.mask.shape}")


@runtime_checkable
class Describer(Protocol):
    """Describes fragments: one string per item, in order."""

    name: str
    """Registry name of the backend (recorded with every description)."""
    max_batch: int
    """Most items the backend takes in one :meth:`describe` call."""
    # A backend whose text depends on ``DescribeItem.class_name`` says so with a class attribute
    # ``names_classes = True``; the describe step then also describes each classed item without
    # its class, for the class-free feature reconciliation compares (see ``names_classes``).

    def describe(self, items: list[DescribeItem]) -> list[str]:
        """One description per item (same order, same length)."""
        ...


def names_classes(describer: Describer) -> bool:
    """Whether ``describer``'s text depends on the item's ``class_name`` (the attribute describer
    puts the class first; a VLM describes what it sees whatever the detector said)."""
    return bool(getattr(getattr(describer, "inner", describer), "names_classes", False))


DescriberFactory = Callable[[DescriberConfig], Describer]
"""Builds a describer from its config (the registry: :mod:`daaam_cli.models.registry`)."""


class BatchingDescriber:
    """A :class:`Describer` that feeds another one in chunks of at most ``max_batch`` items."""

    def __init__(self, inner: Describer, max_batch: int = 64) -> None:
        if max_batch < 1:
            raise ValueError(f"max_batch must be >= 1, found {max_batch}")
        self.inner = inner
        self.name = inner.name
        self.max_batch = min(max_batch, inner.max_batch)
        self.batch_sizes: list[int] = []

    def describe(self, items: list[DescribeItem]) -> list[str]:
        out: list[str] = []
        for start in range(0, len(items), self.max_batch):
            chunk = items[start:start + self.max_batch]
            texts = self.inner.describe(chunk)
            if len(texts) != len(chunk):
                raise RuntimeError(
                    f"describer '{self.inner.name}' returned {len(texts)} descriptions for {len(chunk)} items")
            self.batch_sizes.append(len(chunk))
            out.extend(texts)
        return out


@dataclass(frozen=True)
class DescribeResult:
    """One finished description: ``id`` is the submission number, ``key`` the caller's id."""

    id: int
    key: Hashable
    text: str


@dataclass
class QueueStats:
    """What a :class:`DescribeQueue` did: model batches, items and seconds inside the model."""

    batches: int = 0
    items: int = 0
    model_s: float = 0.0
    batch_sizes: list[int] = field(default_factory=list)


class DescribeQueue:
    """Accumulates items and describes them in batches, returning results in submission order.

    ``submit`` never calls the model; ``flush()`` describes everything pending once at least
    ``min_pending`` items wait (in model batches of at most ``max_batch``), and
    ``flush(force=True)`` describes whatever is left (end of a window or a recording).
    """

    def __init__(self, describer: Describer, min_pending: int = 32, max_batch: int = 64) -> None:
        if min_pending < 1 or max_batch < 1:
            raise ValueError(f"min_pending and max_batch must be >= 1, found {min_pending}, {max_batch}")
        self.describer = describer
        self.min_pending = min_pending
        self.max_batch = min(max_batch, describer.max_batch)
        self._pending: list[tuple[int, Hashable, DescribeItem]] = []
        self._next_id = 0
        self.stats = QueueStats()

    @classmethod
    def from_config(cls, describer: Describer, cfg: DescriberConfig) -> DescribeQueue:
        return cls(describer, min_pending=cfg.min_pending, max_batch=cfg.max_batch)

    def __len__(self) -> int:
        return len(self._pending)

    @property
    def ready(self) -> bool:
        """Whether enough items wait for :meth:`flush` to call the model."""
        return len(self._pending) >= self.min_pending

    def submit(self, item: DescribeItem, key: Hashable = None) -> int:
        """Queue ``item``; returns its id (submission number). ``key`` comes back with the result."""
        item_id = self._next_id
        self._next_id += 1
        self._pending.append((item_id, item_id if key is None else key, item))
        return item_id

    def submit_many(self, items: Sequence[DescribeItem], keys: Sequence[Hashable] | None = None) -> list[int]:
        """Queue several items (``keys`` aligned with ``items`` or None)."""
        if keys is not None and len(keys) != len(items):
            raise ValueError(f"{len(keys)} keys for {len(items)} items")
        return [self.submit(it, None if keys is None else keys[i]) for i, it in enumerate(items)]

    def flush(self, force: bool = False) -> list[DescribeResult]:
        """Describe the pending items if ``ready`` (or ``force``); results in submission order."""
        if not self._pending or (not force and not self.ready):
            return []
        pending, self._pending = self._pending, []
        results: list[DescribeResult] = []
        for start in range(0, len(pending), self.max_batch):
            chunk = pending[start:start + self.max_batch]
            t0 = time.perf_counter()
            try:
                texts = self.describer.describe([it for _, _, it in chunk])
            except BaseException:
                # Keep what was not described so a caller may retry or report it.
                self._pending = pending[start:] + self._pending
                raise
            self.stats.model_s += time.perf_counter() - t0
            if len(texts) != len(chunk):
                raise RuntimeError(
                    f"describer '{self.describer.name}' returned {len(texts)} descriptions for {len(chunk)} items")
            self.stats.batches += 1
            self.stats.items += len(chunk)
            self.stats.batch_sizes.append(len(chunk))
            results.extend(DescribeResult(i, k, t) for (i, k, _), t in zip(chunk, texts, strict=True))
        return results


def describe_all(describer: Describer, items: Sequence[DescribeItem], max_batch: int = 64) -> list[str]:
    """Describe ``items`` in model batches of at most ``max_batch`` (order kept)."""
    queue = DescribeQueue(describer, min_pending=1, max_batch=max_batch)
    queue.submit_many(items)
    return [r.text for r in queue.flush(force=True)]
