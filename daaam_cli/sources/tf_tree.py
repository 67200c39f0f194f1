"""A transform tree (pure numpy): static and time-varying edges, chain lookup between frames.

Edges come from ``/tf_static`` (fixed), ``/tf`` and pose topics (``nav_msgs/Odometry``,
``geometry_msgs/PoseStamped``: parent = header frame, child = child frame or the camera frame),
each stored as ``T_parent_child``. Like tf2, every frame has at most one parent, so the
frames form a forest; a lookup walks both frames up to their common ancestor and composes
the edges, each interpolated at the query stamp (:class:`~daaam_cli.sources.sync.PoseTrack`).

Frame ids are normalised without a leading ``/`` (ROS 1 allowed ``/odom``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from daaam_cli.core.geometry import invert_T
from daaam_cli.sources.sync import PoseTrack


def normalize_frame(frame_id: str) -> str:
    """``'/odom'`` → ``'odom'``; tf2 ids carry no leading slash."""
    return frame_id.strip().lstrip("/")


@dataclass
class _Edge:
    parent: str
    source: str  # where the edge came from: "/tf_static", "/tf", a pose topic
    static_T: np.ndarray | None = None
    stamps: list[int] = field(default_factory=list)
    Ts: list[np.ndarray] = field(default_factory=list)
    track: PoseTrack | None = None

    @property
    def is_static(self) -> bool:
        return self.static_T is not None

    def at(self, stamp_ns: int, tolerance_ns: int) -> np.ndarray | None:
        if self.static_T is not None:
            return self.static_T
        if self.track is None:
            self.track = PoseTrack.from_samples(self.stamps, self.Ts)
        return self.track.at(stamp_ns, tolerance_ns)


class TfTree:
    """Frames connected by ``T_parent_child`` edges; ``lookup`` composes chains at a stamp."""

    def __init__(self) -> None:
        self._edges: dict[str, _Edge] = {}  # child → edge to its parent
        self.notes: list[str] = []  # conflicts seen while building (ignored re-parenting)

    # -- building ---------------------------------------------------------------------------

    def _edge(self, parent: str, child: str, source: str, static: bool) -> _Edge | None:
        parent, child = normalize_frame(parent), normalize_frame(child)
        if not parent or not child or parent == child:
            return None
        edge = self._edges.get(child)
        if edge is None:
            if self._is_ancestor(child, parent):
                self._note(f"ignored {source} edge {parent} → {child}: it would close a loop")
                return None
            edge = _Edge(parent, source)
            self._edges[child] = edge
            return edge
        if edge.parent != parent:
            self._note(f"frame '{child}' has parent '{edge.parent}' ({edge.source}); "
                       f"ignored a second parent '{parent}' from {source}")
            return None
        if edge.is_static != static or (not static and edge.source != source):
            self._note(f"edge {parent} → {child} from {source} ignored: it already comes from {edge.source}")
            return None
        return edge

    def _note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    def add_static(self, parent: str, child: str, T_parent_child: np.ndarray, source: str = "/tf_static") -> None:
        """A fixed edge (a later message for the same edge replaces it, as in tf2)."""
        edge = self._edge(parent, child, source, static=True)
        if edge is not None:
            edge.static_T = np.asarray(T_parent_child, dtype=np.float64).reshape(4, 4)

    def add_sample(self, parent: str, child: str, stamp_ns: int, T_parent_child: np.ndarray,
                   source: str = "/tf") -> None:
        """One time-stamped sample of a moving edge."""
        edge = self._edge(parent, child, source, static=False)
        if edge is not None:
            edge.stamps.append(int(stamp_ns))
            edge.Ts.append(np.asarray(T_parent_child, dtype=np.float64).reshape(4, 4))
            edge.track = None

    def add_samples(self, parent: str, child: str, stamps_ns: np.ndarray, T_parent_child: np.ndarray,
                    source: str = "/tf") -> None:
        """Many samples of a moving edge: ``stamps_ns`` (N,), ``T_parent_child`` (N, 4, 4)."""
        edge = self._edge(parent, child, source, static=False)
        if edge is not None:
            edge.stamps.extend(int(s) for s in np.asarray(stamps_ns).reshape(-1))
            edge.Ts.extend(np.asarray(T_parent_child, dtype=np.float64).reshape(-1, 4, 4))
            edge.track = None

    def has_edge(self, parent: str, child: str) -> bool:
        edge = self._edges.get(normalize_frame(child))
        return edge is not None and edge.parent == normalize_frame(parent)

    # -- queries ----------------------------------------------------------------------------

    @property
    def frames(self) -> list[str]:
        names = set(self._edges)
        names.update(e.parent for e in self._edges.values())
        return sorted(names)

    def __contains__(self, frame: str) -> bool:
        f = normalize_frame(frame)
        return f in self._edges or any(e.parent == f for e in self._edges.values())

    def parent(self, frame: str) -> str | None:
        edge = self._edges.get(normalize_frame(frame))
        return None if edge is None else edge.parent

    def ancestors(self, frame: str) -> list[str]:
        """``[frame, parent, grandparent, …, root]``."""
        chain = [normalize_frame(frame)]
        while chain[-1] in self._edges:
            chain.append(self._edges[chain[-1]].parent)
        return chain

    def _is_ancestor(self, maybe_ancestor: str, frame: str) -> bool:
        return maybe_ancestor in self.ancestors(frame)

    def root_of(self, frame: str) -> str:
        return self.ancestors(frame)[-1]

    def roots(self) -> list[str]:
        return sorted({self.root_of(f) for f in self.frames})

    def is_static_chain(self, target: str, source: str) -> bool:
        """True when every edge between the two frames is static."""
        path = self.path(target, source)
        return path is not None and all(self._edges[c].is_static for c in path[0] + path[1])

    def path(self, target: str, source: str) -> tuple[list[str], list[str]] | None:
        """The children whose edges lie between ``target`` and their common ancestor, and
        between ``source`` and it; None when the frames are not connected."""
        up_t = self.ancestors(target)
        up_s = self.ancestors(source)
        common = next((f for f in up_s if f in set(up_t)), None)
        if common is None:
            return None
        return up_t[: up_t.index(common)], up_s[: up_s.index(common)]

    def chain_frames(self, target: str, source: str) -> list[str]:
        """Frames from ``target`` to ``source`` through their common ancestor ([] if unconnected)."""
        path = self.path(target, source)
        if path is None:
            return []
        up_t = self.ancestors(target)[: len(path[0]) + 1]
        up_s = self.ancestors(source)[: len(path[1]) + 1]
        return up_t + up_s[::-1][1:]

    def chain_sources(self, target: str, source: str) -> list[str]:
        """Where the edges between two frames came from (topics, in chain order, unique)."""
        path = self.path(target, source)
        if path is None:
            return []
        out: list[str] = []
        for child in path[0] + path[1][::-1]:
            if self._edges[child].source not in out:
                out.append(self._edges[child].source)
        return out

    def can_transform(self, target: str, source: str) -> bool:
        return self.path(target, source) is not None

    def lookup(self, target: str, source: str, stamp_ns: int, tolerance_ns: int) -> np.ndarray | None:
        """``T_target_source`` (4×4, maps points in ``source`` to ``target``) at ``stamp_ns``.

        Every moving edge on the chain is interpolated at the stamp and must have samples
        within ``tolerance_ns``; otherwise None. Raises KeyError when the frames are not
        connected (check :meth:`can_transform` first).
        """
        path = self.path(target, source)
        if path is None:
            raise KeyError(f"frames '{target}' and '{source}' are not connected")
        T_common_target = np.eye(4)
        for child in path[0]:  # child frames from target upwards
            T = self._edges[child].at(stamp_ns, tolerance_ns)
            if T is None:
                return None
            T_common_target = T @ T_common_target
        T_common_source = np.eye(4)
        for child in path[1]:
            T = self._edges[child].at(stamp_ns, tolerance_ns)
            if T is None:
                return None
            T_common_source = T @ T_common_source
        if not path[0]:
            return T_common_source
        return invert_T(T_common_target) @ T_common_source

    def sample_stamps(self, target: str, source: str) -> np.ndarray:
        """Stamps of the moving edges between two frames (sorted, unique), for summaries and tests."""
        path = self.path(target, source)
        if path is None:
            return np.zeros(0, np.int64)
        stamps: set[int] = set()
        for child in path[0] + path[1]:
            stamps.update(self._edges[child].stamps)
        return np.array(sorted(stamps), dtype=np.int64)

    def describe(self) -> str:
        """``'map → odom (/tf_static), odom → base_link (/tf, 517 samples)'``."""
        if not self._edges:
            return "no transforms"
        parts = []
        for child, e in sorted(self._edges.items(), key=lambda kv: (kv[1].parent, kv[0])):
            what = e.source if e.is_static else f"{e.source}, {len(e.stamps)} samples"
            parts.append(f"{e.parent} → {child} ({what})")
        return ", ".join(parts)
