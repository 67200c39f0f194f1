"""`daaam eval memory`: matching, position / temporal errors, counting and retrieval, computed by hand."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from fake_llm_server import FakeLLMServer
from memory_graph import build_graph, save_run

from daaam_cli.core.scene_graph import ObjectNode
from daaam_cli.errors import InputError
from daaam_cli.evaluate.memory import (
    GroundTruthObject,
    evaluate_memory,
    head_class,
    load_ground_truth,
    match_objects,
    mentions,
)

WORDS = ["mug", "chair", "plant", "person", "lamp", "table", "second"]


def keyword_embed(texts):
    """Counts of a few keywords: ranks that can be worked out by hand."""
    return np.array([[len(re.findall(rf"\b{w}\b", t.lower())) for w in WORDS] for t in texts], dtype=float)


def _gt(path):
    def obj(i, cls, desc, placements=(), visible=(), trajectory=None):
        return {"id": i, "class": cls, "color": "x", "description": desc, "size_xyz": [0.1, 0.1, 0.1],
                "placements": [{"position_xyz": p, "start_s": s, "end_s": e, "room": "kitchen"}
                               for p, s, e in placements],
                "visible_intervals_s": [list(v) for v in visible], "room": "kitchen",
                **({"trajectory": trajectory} if trajectory else {})}

    doc = {"format": "daaam.sim.ground_truth", "schema_version": "1.0", "time_origin_ns": 0, "rooms": [],
           "agent": [], "objects": [
               # moved at 10 s: the graph has it at the second placement (0.1 m off)
               obj(11, "mug", "a red mug", [([1.0, 0.0, 0.8], 0.0, 10.0), ([3.0, 1.0, 0.8], 10.0, None)],
                   [(2.0, 5.0), (15.0, 20.0)]),
               # ranked second for its description: the table outranks it
               obj(12, "chair", "a blue chair next to the table, the table is white", [([2.0, 2.0, 0.45], 0, None)],
                   [(8.0, 9.5)]),
               obj(13, "plant", "a green plant", [([0.5, 1.5, 0.3], 0, None)], [(1.0, 18.0)]),
               obj(14, "bottle", "a yellow bottle", [([5.0, 5.0, 1.0], 0, None)], [(3.0, 3.5)]),  # 0.5 s: ignored
               obj(15, "person", "a person walking", [], [(12.0, 14.0)],
                   trajectory=[[12.0, 0.0, 2.0, 0.9], [14.0, 0.0, 4.0, 0.9]]),
               obj(16, "lamp", "a black lamp", [([-3.0, -3.0, 1.5], 0, None)], [(4.0, 10.0)]),  # never mapped
           ]}
    path.write_text(json.dumps(doc))
    return path


EXPECTED = {
    # considered GT: 11, 12, 13, 15, 16; matched: 11-1 (0.1 m), 12-2 (0.3), 13-3 (0.4), 15-4 (0.0)
    "recall": 4 / 5, "precision": 4 / 6,
    "position_error_median_m": 0.2, "position_error_mean_m": 0.2,
    # first seen |2.5-2| |8-8| |1-1| |12-12|; last seen |19-20| |9-9.5| |18-18| |14-14|
    "first_seen_error_median_s": 0.0, "first_seen_error_mean_s": 0.125,
    "last_seen_error_median_s": 0.25, "last_seen_error_mean_s": 0.375,
    # 90th percentiles (linear): first [0, 0, 0, 0.5] → 0.35; last [0, 0, 0.5, 1] → 0.85
    "first_seen_error_p90_s": 0.35, "last_seen_error_p90_s": 0.85,
    # mug: 2 graph descriptions vs 1 ✗, chair ✓, plant ✓, person ✓, lamp 0 vs 1 ✗
    "counting_accuracy": 3 / 5, "counting_mean_abs_error": 2 / 5,
    "num_gt_objects": 6, "num_gt_considered": 5, "num_graph_objects": 6, "num_matched": 4,
}


def test_metrics_by_hand(tmp_path):
    graph = build_graph(embed=keyword_embed, feature_models={"text": "keywords"})
    doc = evaluate_memory(graph, load_ground_truth(_gt(tmp_path / "gt.json")), keyword_embed)
    m = doc["metrics"]
    for key, value in EXPECTED.items():
        assert m[key] == pytest.approx(value, abs=1e-9), key
    # retrieval: mug, plant, person rank 1; chair rank 2 (the table first); lamp unmatched → miss
    assert (m["retrieval_top1"], m["retrieval_top5"], m["retrieval_top10"]) == pytest.approx((3 / 5, 4 / 5, 4 / 5))
    assert (m["retrieval_top1_matched"], m["retrieval_top5_matched"]) == pytest.approx((3 / 4, 1.0))
    rows = {r["gt_id"]: r for r in doc["objects"]}
    assert rows[12]["retrieval_rank"] == 2 and rows[16]["graph_id"] is None and 14 not in rows
    assert rows[11]["graph_id"] == 1 and rows[11]["distance_m"] == pytest.approx(0.1)
    assert doc["counting"]["mug"] == {"ground_truth": 1, "predicted": 2, "correct": False, "abs_error": 1}
    assert doc["unmatched_graph_ids"] == [5, 6]
    # within 0.35 m the plant (0.4 m off) is no longer matched
    strict = evaluate_memory(graph, load_ground_truth(tmp_path / "gt.json"), None, match_radius_m=0.35)
    assert strict["metrics"]["num_matched"] == 3 and strict["metrics"]["retrieval_top1"] is None


def test_cli_with_real_features(daaam, tmp_path):
    run = save_run(build_graph(), tmp_path / "run")
    gt = _gt(tmp_path / "gt.json")
    rc, out, err = daaam("eval", "memory", run, "--ground-truth", gt, "--json")
    assert rc == 0, err
    doc = json.loads(out)
    for key, value in EXPECTED.items():
        assert doc["metrics"][key] == pytest.approx(value, abs=1e-9), key
    assert doc["metrics"]["retrieval_top10"] == pytest.approx(4 / 5)  # 6 objects: every match is in the top 10
    assert doc["inputs"]["ground_truth"] == str(gt)
    assert json.loads((run / "eval" / "memory.json").read_text())["metrics"] == doc["metrics"]
    rc, out, err = daaam("eval", "memory", run, "--ground-truth", gt, "--out", tmp_path / "m.json")
    assert rc == 0 and "recall" in out and "counting per class" in out and (tmp_path / "m.json").is_file()


def test_bad_ground_truth(daaam, tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"objects": [{"id": 3, "class": "mug", "visible_intervals_s": []}]}))
    with pytest.raises(InputError, match=r"objects\[0\] \(id 3\) has neither 'placements' nor a 'trajectory'"):
        load_ground_truth(bad)
    run = save_run(build_graph(embed=keyword_embed, feature_models={"text": "keywords"}), tmp_path / "run")
    rc, _, err = daaam("eval", "memory", run, "--ground-truth", bad)
    assert rc == 2 and "objects[0] (id 3)" in err and len(err.strip().splitlines()) == 1
    rc, _, err = daaam("eval", "memory", run, "--ground-truth", tmp_path / "none.json")
    assert rc == 2 and "does not exist" in err
    # features of a text model this daaam cannot run: everything but retrieval is measured
    rc, out, err = daaam("eval", "memory", run, "--ground-truth", _gt(tmp_path / "gt.json"), "--json")
    assert rc == 0 and "retrieval was not measured" in err and "'keywords'" in err
    assert json.loads(out)["metrics"]["retrieval_top1"] is None and json.loads(out)["metrics"]["recall"] == 0.8


def test_mentions():
    assert mentions("Two red Mugs on a shelf", "mug") and mentions("a box and boxes", "box")
    assert mentions("people standing", "person") and not mentions("a tablet", "table")
    classes = ["mug", "table", "box", "lamp"]
    assert head_class("a red mug on the pink table", classes) == "mug"
    assert head_class("A wooden table with two mugs", classes) == "table"
    assert head_class("a chair", classes) is None


def test_assignment_maximises_matches():
    """Nearest-pair-first would give B the shared object and leave A unmatched; the assignment matches both."""
    def gt(i, x):
        return GroundTruthObject(i, "box", "", "", np.array([[x, 0.0, 0.0]]), np.zeros((0, 4)), ((0.0, 2.0),))

    def node(i, x):
        p = np.array([x, 0.0, 0.0])
        return ObjectNode(i, "a box", p, p, p, 0.0, 1.0, [(0.0, 1.0)])

    pairs = match_objects([gt("A", 0.0), gt("B", 0.45)], [node(1, 0.3), node(2, 0.75)], 0.5)
    assert [(a, b) for a, b, _ in pairs] == [(0, 0), (1, 1)]


# -- on a real `daaam sim` recording -----------------------------------------------------------

@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    from daaam_cli.cli.main import main

    out = tmp_path_factory.mktemp("sim") / "sim"
    assert main(["sim", "--out", str(out), "--duration", "20", "--rate", "5", "--width", "160", "--height",
                 "120"]) == 0
    return out


def oracle_graph(gt: dict, min_visible_s: float = 1.0):
    """A scene graph that remembers exactly the ground truth's objects seen for >= 1 s."""
    from memory_graph import minilm

    from daaam_cli.core.scene_graph import AgentPose, Placement, SceneGraph
    from daaam_cli.models.embedder import feature_record

    model = minilm()
    seen = [o for o in gt["objects"] if sum(b - a for a, b in o["visible_intervals_s"]) >= min_visible_s]
    feats = model.embed([o["description"] for o in seen])
    nodes = []
    for o, feat in zip(seen, feats, strict=True):
        first, last = o["visible_intervals_s"][0][0], o["visible_intervals_s"][-1][1]
        traj = [tuple(row) for row in o.get("trajectory") or []]
        pos = np.array(traj[-1][1:4]) if traj else np.array(o["placements"][-1]["position_xyz"])
        placements = [Placement(np.array(p["position_xyz"]), p["start_s"], p["end_s"] or last) for p in o["placements"]]
        nodes.append(ObjectNode(o["id"], o["description"], pos, pos - 0.1, pos + 0.1, first, last,
                                [tuple(v) for v in o["visible_intervals_s"]], placements=placements,
                                dynamic=bool(traj), trajectory=traj, feature=feat))
    agent = [AgentPose(a["t_s"], np.array(a["position_xyz"]), a["yaw"]) for a in gt["agent"]]
    return SceneGraph(objects=nodes, agent=agent, time_origin_ns=gt["time_origin_ns"],
                      feature_models=feature_record(model).to_dict())


def test_oracle_memory_of_a_sim_recording(daaam, sim_dir, tmp_path):
    gt = json.loads((sim_dir / "ground_truth.json").read_text())
    run = save_run(oracle_graph(gt), tmp_path / "run")
    rc, out, err = daaam("eval", "memory", run, "--ground-truth", sim_dir / "ground_truth.json", "--json")
    assert rc == 0, err
    m = json.loads(out)["metrics"]
    assert m["num_gt_objects"] == len(gt["objects"]) and m["num_gt_considered"] == m["num_graph_objects"] > 3
    assert m["recall"] == 1.0 and m["precision"] == 1.0
    assert m["position_error_median_m"] == 0.0 and m["first_seen_error_mean_s"] == 0.0
    assert m["last_seen_error_mean_s"] == 0.0
    assert m["retrieval_top10"] == 1.0 and m["retrieval_top1"] >= 0.8
    assert m["counting_accuracy"] == 1.0  # "a red mug on the pink table" counts as a mug only


def test_eval_run_on_sim_questions(daaam, sim_dir, tmp_path):
    from fake_llm_server import answer

    gt = json.loads((sim_dir / "ground_truth.json").read_text())
    run = save_run(oracle_graph(gt), tmp_path / "run")
    constant = {"binary": "yes", "position": [0.0, 0.0, 0.0], "time": 0.0, "duration": 10.0, "text": "2"}

    def reply(body):
        wanted = re.search(r"Answer type: (\w+)", body["messages"][1]["content"]).group(1)
        return answer(wanted, constant[wanted])

    questions = json.loads((sim_dir / "questions.json").read_text())["data"]
    with FakeLLMServer([reply] * len(questions)) as server:
        rc, out, err = daaam("eval", "run", run, "--questions", sim_dir / "questions.json", "--json",
                             "--out", tmp_path / "eval", "--set", f"query.base_url={server.base_url}")
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["run"]["num_questions"] == len(questions) and doc["run"]["num_failed"] == 0
    assert doc["metrics"]["ALL"]["num_questions"] == len(questions)
    traces = json.loads((tmp_path / "eval" / "traces.json").read_text())["questions"]
    for q, t in zip(questions, traces, strict=True):
        assert t["at_s"] == pytest.approx(q["current_time"] - q["start_time"], abs=1e-6)
