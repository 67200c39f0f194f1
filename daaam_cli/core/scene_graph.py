"""The 4D scene-graph model shared by the exporters and the query tools.

Layers: objects (with description history, observation timeline, placements over time and
a trajectory when dynamic), traversability places and their edges, regions, and the
agent's trajectory. Times are seconds from the start of the recording (``time_origin_ns``),
positions metres in the world frame whose up direction is ``up_world``.

``to_dict`` / ``from_dict`` give the ``scene_graph.json`` layout documented in
``docs/scene_graph.md`` (format ``daaam.scene_graph``, schema 1.x).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

FORMAT = "daaam.scene_graph"
SCHEMA_VERSION = "1.3"  # 1.1: objects carry class_name, class_score, class_votes; 1.2: absent_since_s;
# 1.3: depthless


@dataclass
class DescriptionEntry:
    description: str
    start_s: float
    end_s: float


@dataclass
class Placement:
    """Where an object stood during ``[start_s, end_s]`` (several for a moved object);
    ``absent_since_s``: the first time after ``end_s`` the place was seen empty (None: never
    seen empty, as far as the recording shows)."""

    position_xyz: np.ndarray
    start_s: float
    end_s: float
    absent_since_s: float | None = None

    def present_at(self, t_s: float) -> bool:
        """Whether the memory shows the object here at ``t_s`` (placed by then, not seen gone)."""
        return self.start_s <= t_s and (self.absent_since_s is None or t_s < self.absent_since_s)


@dataclass
class ObjectNode:
    id: int
    description: str
    position_xyz: np.ndarray
    bbox_min_xyz: np.ndarray
    bbox_max_xyz: np.ndarray
    first_seen_s: float
    last_seen_s: float
    observation_timeline: list[tuple[float, float]]
    history: list[DescriptionEntry] = field(default_factory=list)
    placements: list[Placement] = field(default_factory=list)
    region_id: int | None = None
    dynamic: bool = False
    trajectory: list[tuple[float, float, float, float]] = field(default_factory=list)  # (t_s, x, y, z)
    feature: np.ndarray | None = None
    fragment_ids: list[int] = field(default_factory=list)
    num_observations: int = 0
    class_name: str | None = None  # COCO name from the detector's votes, None when unsupported
    class_score: float = 0.0  # the class's share of the object's votes
    class_votes: dict[str, float] = field(default_factory=dict)  # class name → summed vote weight
    depthless: bool = False  # placed by triangulating detections, its surface unmeasured (map.depthless)

    def position_at(self, t_s: float) -> np.ndarray:
        """Best estimate of where the object was at ``t_s`` (trajectory, placements, else position)."""
        if self.trajectory:
            traj = np.asarray(self.trajectory, dtype=np.float64)
            k = int(np.argmin(np.abs(traj[:, 0] - t_s)))
            return traj[k, 1:4]
        for p in self.placements:
            if p.start_s <= t_s <= p.end_s:
                return np.asarray(p.position_xyz)
        past = [p for p in self.placements if p.start_s <= t_s]
        if past:
            return np.asarray(max(past, key=lambda p: p.start_s).position_xyz)
        return np.asarray(self.position_xyz)


@dataclass
class PlaceNode:
    id: int
    position_xyz: np.ndarray
    description: str = ""
    region_id: int | None = None
    size_xy_m: tuple[float, float] = (0.0, 0.0)
    first_seen_s: float = 0.0
    last_seen_s: float = 0.0
    feature: np.ndarray | None = None


@dataclass
class RegionVisit:
    enter_s: float
    exit_s: float
    entry_xyz: np.ndarray
    exit_xyz: np.ndarray


@dataclass
class RegionNode:
    id: int
    name: str
    description: str
    place_ids: list[int]
    object_ids: list[int]
    visits: list[RegionVisit] = field(default_factory=list)
    position_xyz: np.ndarray | None = None
    feature: np.ndarray | None = None


@dataclass
class AgentPose:
    t_s: float
    position_xyz: np.ndarray
    yaw: float  # heading about up_world, radians, 0 along the world's first horizontal axis


@dataclass
class SceneGraph:
    objects: list[ObjectNode] = field(default_factory=list)
    places: list[PlaceNode] = field(default_factory=list)
    place_edges: list[tuple[int, int]] = field(default_factory=list)
    regions: list[RegionNode] = field(default_factory=list)
    agent: list[AgentPose] = field(default_factory=list)
    time_origin_ns: int = 0
    up_world: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    feature_models: dict[str, Any] = field(default_factory=dict)
    metadata: dict[str, Any] = field(default_factory=dict)

    # -- lookups ----------------------------------------------------------------------------
    def object(self, object_id: int) -> ObjectNode:
        for o in self.objects:
            if o.id == object_id:
                return o
        raise KeyError(object_id)

    def region(self, region_id: int) -> RegionNode:
        for r in self.regions:
            if r.id == region_id:
                return r
        raise KeyError(region_id)

    @property
    def duration_s(self) -> float:
        return float(self.agent[-1].t_s) if self.agent else 0.0

    # -- temporal filtering -----------------------------------------------------------------
    def at(self, t_s: float) -> SceneGraph:
        """The memory as it stood at ``t_s``: only what had been observed by then.

        Objects first seen after ``t_s`` are dropped; kept objects have their timeline,
        history, placements and trajectory cut at ``t_s``; places first seen later are
        dropped, regions left without places are dropped, agent poses after ``t_s`` too.
        """
        objects = []
        for o in self.objects:
            if o.first_seen_s > t_s:
                continue
            timeline = [(s, min(e, t_s)) for s, e in o.observation_timeline if s <= t_s]
            history = [DescriptionEntry(h.description, h.start_s, min(h.end_s, t_s))
                       for h in o.history if h.start_s <= t_s]
            placements = [Placement(p.position_xyz, p.start_s, min(p.end_s, t_s),
                                    p.absent_since_s if p.absent_since_s is not None and p.absent_since_s <= t_s
                                    else None)  # not yet known at t_s
                          for p in o.placements if p.start_s <= t_s]
            traj = [row for row in o.trajectory if row[0] <= t_s]
            last_seen = max([e for _, e in timeline], default=o.first_seen_s)
            position = o.position_xyz
            if placements:
                position = placements[-1].position_xyz
            if traj:
                position = np.asarray(traj[-1][1:4])
            # the current description, unless ``t_s`` cuts the history (then the latest before it)
            description = o.description if len(history) == len(o.history) else (
                history[-1].description if history else o.description)
            objects.append(ObjectNode(
                id=o.id, description=description, position_xyz=np.asarray(position),
                bbox_min_xyz=o.bbox_min_xyz, bbox_max_xyz=o.bbox_max_xyz, first_seen_s=o.first_seen_s,
                last_seen_s=last_seen, observation_timeline=timeline, history=history, placements=placements,
                region_id=o.region_id, dynamic=o.dynamic, trajectory=traj, feature=o.feature,
                fragment_ids=list(o.fragment_ids), num_observations=o.num_observations,
                class_name=o.class_name, class_score=o.class_score, class_votes=dict(o.class_votes),
                depthless=o.depthless))
        places = [p for p in self.places if p.first_seen_s <= t_s]
        place_ids = {p.id for p in places}
        object_ids = {o.id for o in objects}
        edges = [(a, b) for a, b in self.place_edges if a in place_ids and b in place_ids]
        regions = []
        for r in self.regions:
            kept = [p for p in r.place_ids if p in place_ids]
            if not kept:
                continue
            visits = [RegionVisit(v.enter_s, min(v.exit_s, t_s), v.entry_xyz, v.exit_xyz)
                      for v in r.visits if v.enter_s <= t_s]
            regions.append(RegionNode(r.id, r.name, r.description, kept,
                                      [o for o in r.object_ids if o in object_ids], visits, r.position_xyz,
                                      r.feature))
        agent = [a for a in self.agent if a.t_s <= t_s]
        return SceneGraph(objects, places, edges, regions, agent, self.time_origin_ns, self.up_world,
                          dict(self.feature_models), dict(self.metadata, filtered_at_s=t_s))

    # -- (de)serialisation ------------------------------------------------------------------
    def to_dict(self, with_features: bool = True) -> dict[str, Any]:
        def vec(v: Any) -> list[float] | None:
            return None if v is None else [float(x) for x in np.asarray(v).ravel()]

        return {
            "format": FORMAT,
            "schema_version": SCHEMA_VERSION,
            "time_origin_ns": int(self.time_origin_ns),
            "up_world": vec(self.up_world),
            "feature_models": self.feature_models,
            "metadata": self.metadata,
            "objects": [{
                "id": o.id,
                "description": o.description,
                "class_name": o.class_name,
                "class_score": float(o.class_score),
                "class_votes": {str(k): float(v) for k, v in o.class_votes.items()},
                "history": [{"description": h.description, "start_s": h.start_s, "end_s": h.end_s} for h in o.history],
                "position_xyz": vec(o.position_xyz),
                "bbox_min_xyz": vec(o.bbox_min_xyz),
                "bbox_max_xyz": vec(o.bbox_max_xyz),
                "first_seen_s": o.first_seen_s,
                "last_seen_s": o.last_seen_s,
                "observation_timeline": [[float(s), float(e)] for s, e in o.observation_timeline],
                "placements": [{"position_xyz": vec(p.position_xyz), "start_s": p.start_s, "end_s": p.end_s,
                                "absent_since_s": p.absent_since_s} for p in o.placements],
                "region_id": o.region_id,
                "dynamic": bool(o.dynamic),
                "depthless": bool(o.depthless),
                "trajectory": [[float(x) for x in row] for row in o.trajectory],
                "fragment_ids": [int(f) for f in o.fragment_ids],
                "num_observations": int(o.num_observations),
                **({"feature": vec(o.feature)} if with_features else {}),
            } for o in self.objects],
            "places": [{
                "id": p.id, "position_xyz": vec(p.position_xyz), "description": p.description,
                "region_id": p.region_id, "size_xy_m": [float(x) for x in p.size_xy_m],
                "first_seen_s": p.first_seen_s, "last_seen_s": p.last_seen_s,
                **({"feature": vec(p.feature)} if with_features else {}),
            } for p in self.places],
            "place_edges": [[int(a), int(b)] for a, b in self.place_edges],
            "regions": [{
                "id": r.id, "name": r.name, "description": r.description,
                "place_ids": [int(x) for x in r.place_ids], "object_ids": [int(x) for x in r.object_ids],
                "visits": [{"enter_s": v.enter_s, "exit_s": v.exit_s, "entry_xyz": vec(v.entry_xyz),
                            "exit_xyz": vec(v.exit_xyz)} for v in r.visits],
                "position_xyz": vec(r.position_xyz),
                **({"feature": vec(r.feature)} if with_features else {}),
            } for r in self.regions],
            "agent": [{"t_s": a.t_s, "position_xyz": vec(a.position_xyz), "yaw": a.yaw} for a in self.agent],
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> SceneGraph:
        from daaam_cli.errors import ArtifactError

        if data.get("format") != FORMAT:
            raise ArtifactError(f"not a daaam scene graph (format {data.get('format')!r}, expected {FORMAT!r})")
        major = str(data.get("schema_version", "0")).split(".")[0]
        if major != SCHEMA_VERSION.split(".")[0]:
            raise ArtifactError(f"scene graph schema v{data.get('schema_version')} is not readable by this daaam "
                                f"(reads v{SCHEMA_VERSION}); rerun `daaam export` with --force")

        def arr(v: Any) -> np.ndarray | None:
            return None if v is None else np.asarray(v, dtype=np.float64)

        def arr3(v: Any) -> np.ndarray:
            return np.asarray(v, dtype=np.float64)

        objects = [ObjectNode(
            id=int(o["id"]), description=o["description"], position_xyz=arr3(o["position_xyz"]),
            bbox_min_xyz=arr3(o["bbox_min_xyz"]), bbox_max_xyz=arr3(o["bbox_max_xyz"]),
            first_seen_s=float(o["first_seen_s"]), last_seen_s=float(o["last_seen_s"]),
            observation_timeline=[(float(s), float(e)) for s, e in o["observation_timeline"]],
            history=[DescriptionEntry(h["description"], float(h["start_s"]), float(h["end_s"]))
                     for h in o.get("history", [])],
            placements=[Placement(arr3(p["position_xyz"]), float(p["start_s"]), float(p["end_s"]),
                                  None if p.get("absent_since_s") is None else float(p["absent_since_s"]))
                        for p in o.get("placements", [])],
            region_id=o.get("region_id"), dynamic=bool(o.get("dynamic", False)),
            trajectory=[tuple(float(x) for x in row) for row in o.get("trajectory", [])],  # type: ignore[misc]
            feature=arr(o.get("feature")), fragment_ids=[int(f) for f in o.get("fragment_ids", [])],
            num_observations=int(o.get("num_observations", 0)),
            class_name=o.get("class_name"), class_score=float(o.get("class_score") or 0.0),
            class_votes={str(k): float(v) for k, v in (o.get("class_votes") or {}).items()},
            depthless=bool(o.get("depthless", False)),
        ) for o in data.get("objects", [])]
        places = [PlaceNode(
            id=int(p["id"]), position_xyz=arr3(p["position_xyz"]), description=p.get("description", ""),
            region_id=p.get("region_id"), size_xy_m=tuple(p.get("size_xy_m", (0.0, 0.0))),  # type: ignore[arg-type]
            first_seen_s=float(p.get("first_seen_s", 0.0)), last_seen_s=float(p.get("last_seen_s", 0.0)),
            feature=arr(p.get("feature")),
        ) for p in data.get("places", [])]
        regions = [RegionNode(
            id=int(r["id"]), name=r.get("name", ""), description=r.get("description", ""),
            place_ids=[int(x) for x in r.get("place_ids", [])], object_ids=[int(x) for x in r.get("object_ids", [])],
            visits=[RegionVisit(float(v["enter_s"]), float(v["exit_s"]), arr3(v["entry_xyz"]), arr3(v["exit_xyz"]))
                    for v in r.get("visits", [])],
            position_xyz=arr(r.get("position_xyz")), feature=arr(r.get("feature")),
        ) for r in data.get("regions", [])]
        agent = [AgentPose(float(a["t_s"]), arr3(a["position_xyz"]), float(a["yaw"])) for a in data.get("agent", [])]
        return SceneGraph(objects, places, [(int(a), int(b)) for a, b in data.get("place_edges", [])], regions, agent,
                          int(data.get("time_origin_ns", 0)), arr3(data.get("up_world") or [0, 0, 1]),
                          data.get("feature_models", {}), data.get("metadata", {}))
