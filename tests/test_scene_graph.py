"""Scene-graph model: JSON round trip, temporal filtering, and the agent tools."""

from __future__ import annotations

import json

import numpy as np
import pytest

from daaam_cli.core.scene_graph import (
    AgentPose,
    DescriptionEntry,
    ObjectNode,
    Placement,
    PlaceNode,
    RegionNode,
    RegionVisit,
    SceneGraph,
)
from daaam_cli.errors import ArtifactError, InputError
from daaam_cli.query import tools


def _onehot(i: int, dim: int = 8) -> np.ndarray:
    v = np.zeros(dim)
    v[i] = 1.0
    return v


def _graph() -> SceneGraph:
    mug = ObjectNode(1, "a red mug", np.array([1.0, 0, 0.8]), np.array([0.95, -0.05, 0.75]),
                     np.array([1.05, 0.05, 0.85]), 2.0, 20.0, [(2.0, 5.0), (15.0, 20.0)],
                     history=[DescriptionEntry("a mug", 2.0, 5.0), DescriptionEntry("a red mug", 15.0, 20.0)],
                     placements=[Placement(np.array([1.0, 0, 0.8]), 2.0, 10.0),
                                 Placement(np.array([3.0, 1, 0.8]), 10.0, 20.0)],
                     region_id=0, feature=_onehot(0))
    chair = ObjectNode(2, "a blue chair", np.array([2.0, 2.0, 0.45]), np.array([1.7, 1.7, 0]),
                       np.array([2.3, 2.3, 0.9]), 8.0, 9.0, [(8.0, 9.0)], region_id=1, feature=_onehot(1))
    person = ObjectNode(3, "a person", np.array([0.0, 3.0, 0.9]), np.zeros(3), np.ones(3), 12.0, 14.0,
                        [(12.0, 14.0)], dynamic=True, trajectory=[(12.0, 0, 2, 0.9), (14.0, 0, 4, 0.9)],
                        feature=_onehot(2))
    places = [PlaceNode(0, np.array([0.5, 0, 0]), "wooden floor", 0, (1.0, 1.0), 0.0, 20.0),
              PlaceNode(1, np.array([2.0, 2.5, 0]), "carpet", 1, (1.0, 1.0), 7.0, 20.0)]
    regions = [RegionNode(0, "kitchen", "a kitchen with a red mug", [0], [1],
                          [RegionVisit(0.0, 6.0, np.zeros(3), np.ones(3))]),
               RegionNode(1, "office", "an office with a chair", [1], [2],
                          [RegionVisit(6.0, 20.0, np.ones(3), np.ones(3))])]
    agent = [AgentPose(float(t), np.array([0.1 * t, 0, 0]), 0.0) for t in range(21)]
    return SceneGraph([mug, chair, person], places, [(0, 1)], regions, agent, time_origin_ns=123,
                      feature_models={"text": "test-onehot"})


def embed(texts):
    words = ["mug", "chair", "person"]
    return np.stack([_onehot(next((i for i, w in enumerate(words) if w in t), 3)) for t in texts])


def test_json_round_trip():
    g = _graph()
    data = json.loads(json.dumps(g.to_dict()))
    back = SceneGraph.from_dict(data)
    assert back.to_dict() == g.to_dict()
    with pytest.raises(ArtifactError, match="schema"):
        SceneGraph.from_dict({**data, "schema_version": "2.0"})


def test_temporal_filter_cuts_everything_observed_later():
    g = _graph().at(9.5)
    assert [o.id for o in g.objects] == [1, 2]
    mug = g.object(1)
    assert mug.observation_timeline == [(2.0, 5.0)] and mug.last_seen_s == 5.0
    assert [h.description for h in mug.history] == ["a mug"] and mug.description == "a mug"
    np.testing.assert_allclose(mug.position_xyz, [1.0, 0, 0.8])  # not yet moved
    assert [p.id for p in g.places] == [0, 1] and g.agent[-1].t_s == 9.0
    early = _graph().at(3.0)
    assert [p.id for p in early.places] == [0] and [r.id for r in early.regions] == [0]
    assert early.place_edges == []


def test_position_at_uses_placements_and_trajectory():
    g = _graph()
    np.testing.assert_allclose(g.object(1).position_at(5.0), [1.0, 0, 0.8])
    np.testing.assert_allclose(g.object(1).position_at(15.0), [3.0, 1, 0.8])
    np.testing.assert_allclose(g.object(3).position_at(14.0), [0, 4, 0.9])


def test_tools():
    g = _graph()
    hits = tools.semantic_search(g, "where is my mug", embed, top_k=2)
    assert hits[0]["id"] == 1 and hits[0]["score"] == pytest.approx(1.0) and len(hits) == 2
    assert [h["id"] for h in tools.semantic_search(g, "chair", embed, at_s=5.0)] == [1]
    near = tools.fragments_in_radius(g, [2.0, 2.0, 0.5], radius_m=1.0)
    assert [r["id"] for r in near] == [2]
    info = tools.region_information(g)
    assert info[1]["name"] == "office" and info[1]["time_spent_s"] == 14.0
    assert [r["id"] for r in tools.objects_in_region(g, 1, "chair", embed)] == [2]
    with pytest.raises(InputError, match="known regions: 0, 1"):
        tools.objects_in_region(g, 7, "chair", embed)
    traj = tools.agent_trajectory(g, 0.0, 20.0)
    assert len(traj) == 10 and traj[0]["t_s"] == 0.0 and traj[-1]["t_s"] == 20.0
    assert tools.agent_trajectory(g, 0.0, 20.0, at_s=10.0)[-1]["t_s"] == 10.0
