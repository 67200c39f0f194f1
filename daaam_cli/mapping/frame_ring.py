"""Frames handed to the map's prepare process through shared memory.

Sending a 640×480 RGB-D frame through a pipe costs the sender ~3 ms and the receiver ~5 ms
of CPU (pickling, the pipe's copies, unpickling): ~10 core-seconds on the demo's 1200 frames,
on a machine whose two cores are both busy. :class:`FrameRing` copies each frame's arrays into
one slot of a shared-memory block instead (well under a millisecond each side) and sends only
the slot and the frame's small fields. Slots are taken round-robin and given back in frame order
(:meth:`FrameRing.release`, when the frame's prepared result has come back), so a slot is never
overwritten while the child may still read it. A frame larger than a slot (a later frame of
another size) travels pickled, as before.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import replace
from multiprocessing import shared_memory
from typing import Any

import numpy as np

from daaam_cli.core.types import RGBDFrame

_ALIGN = 64
PICKLED = "pickled"
SHARED = "shared"


def _arrays(frame: RGBDFrame) -> list[tuple[str, np.ndarray]]:
    """The frame's image-sized arrays: ("rgb" | "depth" | "extra:NAME", array)."""
    return [("rgb", frame.rgb), ("depth", frame.depth_m), *((f"extra:{k}", v) for k, v in frame.extras.items())]


def _aligned(n: int) -> int:
    return (n + _ALIGN - 1) // _ALIGN * _ALIGN


class FrameRing:
    """The sending side: ``slots`` frame-sized slots of one shared-memory block, made with the
    first frame (1.25× its size). Used by one feeding thread (:meth:`pack`) and one consuming
    thread (:meth:`release`); :meth:`close` frees the block."""

    def __init__(self, slots: int = 12) -> None:
        self.slots = max(2, slots)
        self._free = threading.Semaphore(self.slots)
        self._shm: shared_memory.SharedMemory | None = None
        self.slot_bytes = 0
        self._next = 0
        self._sent: deque[bool] = deque()  # per frame sent, in order: whether it holds a slot
        self._lock = threading.Lock()

    def pack(self, frame: RGBDFrame, stop: threading.Event) -> tuple[Any, ...] | None:
        """What to send for ``frame`` (None when ``stop`` was set while waiting for a slot)."""
        arrays = [(key, np.ascontiguousarray(a)) for key, a in _arrays(frame)]
        need = sum(_aligned(a.nbytes) for _, a in arrays)
        if self._shm is None:
            self.slot_bytes = _aligned(int(need * 1.25) + _ALIGN)
            self._shm = shared_memory.SharedMemory(create=True, size=self.slot_bytes * self.slots)
        if need > self.slot_bytes:
            with self._lock:
                self._sent.append(False)
            return (PICKLED, frame)
        while not self._free.acquire(timeout=0.1):
            if stop.is_set():
                return None
        slot, self._next = self._next, (self._next + 1) % self.slots
        layout, offset = [], slot * self.slot_bytes
        for key, a in arrays:
            view = np.ndarray(a.shape, a.dtype, buffer=self._shm.buf, offset=offset)
            view[...] = a
            del view  # no export of the buffer may outlive the copy (close() refuses then)
            layout.append((key, a.dtype.str, a.shape, offset))
            offset += _aligned(a.nbytes)
        with self._lock:
            self._sent.append(True)
        meta = replace(frame, rgb=None, depth_m=None, extras={})
        return (SHARED, self._shm.name, layout, meta)

    def release(self) -> None:
        """The oldest frame sent is done with (its result arrived): its slot may be reused."""
        with self._lock:
            held = self._sent.popleft() if self._sent else False
        if held:
            self._free.release()

    def close(self) -> None:
        if self._shm is not None:
            self._shm.close()
            self._shm.unlink()
            self._shm = None


class FrameReader:
    """The receiving side: frames back from what :meth:`FrameRing.pack` sent (arrays copied out
    of the slot at once, so the slot is free as soon as the frame has been read)."""

    def __init__(self) -> None:
        self._blocks: dict[str, shared_memory.SharedMemory] = {}

    def unpack(self, item: tuple[Any, ...]) -> RGBDFrame:
        if item[0] == PICKLED:
            return item[1]
        _, name, layout, meta = item
        shm = self._blocks.get(name)
        if shm is None:
            shm = self._blocks[name] = _attach(name)
        out: dict[str, np.ndarray] = {}
        for key, dtype, shape, offset in layout:
            out[key] = np.ndarray(shape, np.dtype(dtype), buffer=shm.buf, offset=offset).copy()
        extras = {k.split(":", 1)[1]: v for k, v in out.items() if k.startswith("extra:")}
        return replace(meta, rgb=out["rgb"], depth_m=out["depth"], extras=extras)

    def close(self) -> None:
        for shm in self._blocks.values():
            shm.close()
        self._blocks.clear()


def _attach(name: str) -> shared_memory.SharedMemory:
    """Attach to the sender's block. A spawned child shares its parent's resource tracker, so
    attaching registers nothing new; the sender unlinks the block (:meth:`FrameRing.close`)."""
    return shared_memory.SharedMemory(name=name)
