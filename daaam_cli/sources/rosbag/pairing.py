"""Streaming pairing in bag order: :class:`StreamPairer` pairs colour with depth by header stamp (the
streaming form of :func:`~daaam_cli.sources.sync.pair_stamps`), holding a window of
:data:`REORDER_SLACK_NS`, and :class:`_NearestBuffer` hands each frame the nearest instance image.
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np

from daaam_cli.sources.sync import pair_stamps

REORDER_SLACK_NS = 500_000_000  # how far header stamps may run behind bag order


# -- streaming pairing -----------------------------------------------------------------------

class StreamPairer:
    """Pairs two stamp-tagged streams in bag order with the result of :func:`pair_stamps`.

    Items are held until no later message can change their fate: header stamps may run up to
    ``slack_ns`` behind the newest stamp seen on any stream. ``push`` and ``flush`` return
    ``("pair", a_item, b_item, a_stamp)`` and ``("drop_a" | "drop_b", item, None, stamp)``
    events sorted by the ``a`` stamp. A stamp more than ``slack_ns`` older than its stream's
    newest is a clock jump: everything pending is emitted and pairing restarts.
    """

    def __init__(self, tolerance_ns: int, slack_ns: int = REORDER_SLACK_NS):
        self.tol = int(tolerance_ns)
        self.slack = max(int(slack_ns), 4 * self.tol)
        self._pending: dict[str, list[tuple[int, int, Any]]] = {"a": [], "b": []}
        self._newest: dict[str, int | None] = {"a": None, "b": None}
        self._seq = 0
        self._next_settle = -(2**63)

    def push(self, stream: str, stamp_ns: int, item: Any) -> list[tuple[str, Any, Any, int]]:
        out: list[tuple[str, Any, Any, int]] = []
        newest = self._newest[stream]
        if newest is not None and stamp_ns < newest - self.slack:
            out = self.flush()
        self._seq += 1
        bisect.insort(self._pending[stream], (int(stamp_ns), self._seq, item))
        if self._newest[stream] is None or stamp_ns > self._newest[stream]:  # type: ignore[operator]
            self._newest[stream] = int(stamp_ns)
        horizon = max(v for v in self._newest.values() if v is not None) - self.slack - 2 * self.tol
        if horizon >= self._next_settle:  # settle in batches: pair_stamps runs over the whole window
            out.extend(self._settle(horizon))
            self._next_settle = horizon + self.slack // 8
        return out

    def flush(self) -> list[tuple[str, Any, Any, int]]:
        out = self._settle(None)
        self._newest = {"a": None, "b": None}
        self._next_settle = -(2**63)
        return out

    def _settle(self, horizon: int | None) -> list[tuple[str, Any, Any, int]]:
        a, b = self._pending["a"], self._pending["b"]
        oldest = min((x[0][0] for x in (a, b) if x), default=None)
        if oldest is None or (horizon is not None and oldest > horizon):
            return []
        pairs = pair_stamps(np.array([x[0] for x in a], np.int64), np.array([x[0] for x in b], np.int64), self.tol)
        b_of = dict(pairs)
        a_of = {j: i for i, j in pairs}
        events: list[tuple[int, int, tuple[str, Any, Any, int]]] = []
        done_a: set[int] = set()
        done_b: set[int] = set()
        for i, (sa, seq, item) in enumerate(a):
            if horizon is not None and sa > horizon:
                continue
            j = b_of.get(i)
            if j is None:
                events.append((sa, seq, ("drop_a", item, None, sa)))
                done_a.add(i)
            elif horizon is None or b[j][0] <= horizon + self.tol:
                events.append((sa, seq, ("pair", item, b[j][2], sa)))
                done_a.add(i)
                done_b.add(j)
        for j, (sb, seq, item) in enumerate(b):
            if j in done_b or (horizon is not None and sb > horizon) or j in a_of:
                continue
            events.append((sb, seq, ("drop_b", item, None, sb)))
            done_b.add(j)
        self._pending["a"] = [x for i, x in enumerate(a) if i not in done_a]
        self._pending["b"] = [x for j, x in enumerate(b) if j not in done_b]
        events.sort(key=lambda e: (e[0], e[1]))
        return [e[2] for e in events]


# -- instance images -------------------------------------------------------------------------

class _NearestBuffer:
    """Instance images by stamp; a frame takes the nearest one within tolerance."""

    def __init__(self, tolerance_ns: int):
        self.tol = tolerance_ns
        self.stamps: list[int] = []
        self.items: list[Any] = []

    def add(self, stamp_ns: int, item: Any) -> None:
        k = bisect.bisect_right(self.stamps, stamp_ns)
        self.stamps.insert(k, stamp_ns)
        self.items.insert(k, item)

    def take(self, stamp_ns: int) -> Any | None:
        k = bisect.bisect_left(self.stamps, stamp_ns)
        best = None
        for c in (k - 1, k):
            if 0 <= c < len(self.stamps) and abs(self.stamps[c] - stamp_ns) <= self.tol:
                if best is None or abs(self.stamps[c] - stamp_ns) < abs(self.stamps[best] - stamp_ns):
                    best = c
        # Older entries can no longer match a later frame: drop them to bound memory.
        cut = bisect.bisect_left(self.stamps, stamp_ns - REORDER_SLACK_NS)
        item = self.items[best] if best is not None else None
        if cut:
            del self.stamps[:cut]
            del self.items[:cut]
        return item
