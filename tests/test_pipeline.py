"""The whole pipeline through the CLI on one short simulated recording.

One recording is simulated and run through ``daaam run`` once per module; the tests then
read every artifact back, validate the exports (JSON Schema, networkx / igraph, spark_dsg,
PNG), rerun the pipeline (a no-op, then ``--force``), query the graph, and check the errors a
user meets when stages run out of order or the input has no depth.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
from pathlib import Path

import numpy as np
import pytest

from daaam_cli.artifacts import layout
from daaam_cli.artifacts import map_tables as mt
from daaam_cli.artifacts.frames import FORMAT as FRAMES_FORMAT
from daaam_cli.artifacts.frames import MAJOR as FRAMES_MAJOR
from daaam_cli.artifacts.parquet_io import read_table
from daaam_cli.core.scene_graph import SceneGraph

REPO = Path(__file__).resolve().parents[1]
SCHEMA_PATH = REPO / "docs" / "scene_graph.schema.json"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# 20 s cover the kitchen, the door and the office: fragments, places and two regions (at 12 s the
# kitchen's places cover less than cluster.min_region_area_m2 and it joins the office).
SIM_ARGS = ("--seed", "1", "--preset", "small", "--duration", "20", "--width", "320", "--height", "240")
NUM_FRAMES = 200
EXPORTS = ("scene_graph.json", "scene_graph.graphml", "scene_graph.sparkdsg.json", "scene_graph.png")


def _cli(*args: object) -> tuple[int, str]:
    """Run the CLI outside a test's capsys (module fixtures): (exit code, stderr)."""
    from daaam_cli.cli.main import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main([str(a) for a in args])
    return rc, err.getvalue()


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sim")
    rc, err = _cli("sim", "--out", out, *SIM_ARGS)
    assert rc == 0, err
    return out


@pytest.fixture(scope="module")
def run_dir(sim_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("pipeline") / "run"
    # two map threads whatever the machine: the killed run below maps with one and must agree
    rc, err = _cli("run", sim_dir / "recording.mcap", "--out", run, "--set", "map.workers=2")
    assert rc == 0, err
    return run


@pytest.fixture(scope="module")
def schema() -> dict:
    jsonschema = pytest.importorskip("jsonschema", reason="jsonschema is a test dependency")
    doc = json.loads(SCHEMA_PATH.read_text())
    jsonschema.Draft202012Validator.check_schema(doc)
    return doc


def _validate(schema: dict, data: dict) -> list[str]:
    import jsonschema

    validator = jsonschema.Draft202012Validator(schema)
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in validator.iter_errors(data)]


def _one_line_error(err: str) -> str:
    text = err.strip()
    assert text.startswith("error: ") and "\n" not in text, f"expected one error line, got {err!r}"
    return text


def _write_7scenes(root: Path, num_frames: int = 4, depth_mm: int = 0) -> Path:
    """A tiny 7-Scenes-like folder: 32×24 grey frames with constant depth (0 = none), poses along x."""
    import cv2

    frames = root / "frames"
    frames.mkdir(parents=True)
    np.savetxt(root / "camera-intrinsics.txt", np.array([[30.0, 0, 16], [0, 30.0, 12], [0, 0, 1]]))
    for i in range(num_frames):
        base = str(frames / f"frame-{i:06d}")
        cv2.imwrite(base + ".color.png", np.full((24, 32, 3), 128, np.uint8))
        cv2.imwrite(base + ".depth.png", np.full((24, 32), depth_mm, np.uint16))
        T = np.eye(4)
        T[0, 3] = 0.05 * i
        np.savetxt(base + ".pose.txt", T)
    return root


# -- artifacts ------------------------------------------------------------------------------

def test_every_stage_writes_readable_artifacts(run_dir: Path):
    import open3d as o3d

    from daaam_cli.describe import stage as ds

    frames = read_table(run_dir / layout.FRAMES, FRAMES_FORMAT, FRAMES_MAJOR, columns=["frame_index"])
    assert frames.num_rows == NUM_FRAMES
    tables = {
        layout.MAP_OBSERVATIONS: mt.OBS_FORMAT, layout.MAP_FRAGMENTS: mt.FRAG_FORMAT,
        layout.MAP_PLACES: mt.PLACES_FORMAT, layout.MAP_PLACE_EDGES: mt.EDGES_FORMAT,
        layout.MAP_TRAJECTORY: mt.TRAJ_FORMAT, layout.DESCRIBE_SELECTIONS: ds.SEL_FORMAT,
        layout.DESCRIBE_DESCRIPTIONS: ds.DESC_FORMAT, layout.DESCRIBE_PLACES: ds.PLACE_DESC_FORMAT,
    }
    rows = {rel: read_table(run_dir / rel, fmt, 1).num_rows for rel, fmt in tables.items()}
    assert rows[layout.MAP_TRAJECTORY] == NUM_FRAMES
    for rel in (layout.MAP_OBSERVATIONS, layout.MAP_FRAGMENTS, layout.MAP_PLACES, layout.MAP_PLACE_EDGES,
                layout.DESCRIBE_SELECTIONS, layout.DESCRIBE_DESCRIPTIONS):
        assert rows[rel] > 0, f"{rel} is empty"
    assert rows[layout.DESCRIBE_PLACES] == rows[layout.MAP_PLACES]
    for rel in (layout.INGEST_SUMMARY, layout.MAP_SUMMARY, layout.DESCRIBE_SUMMARY, layout.OPTIMIZE_SUMMARY,
                layout.CLUSTER_SUMMARY):
        assert isinstance(json.loads((run_dir / rel).read_text()), dict)
    map_summary = json.loads((run_dir / layout.MAP_SUMMARY).read_text())
    assert map_summary["workers"] == 2 and map_summary["debug_images"] == 0  # what the run knew, in the file too
    assert map_summary["mapped_while_ingesting"] is True  # with two workers `daaam run` maps as it ingests
    mesh = o3d.io.read_triangle_mesh(str(run_dir / layout.MAP_BACKGROUND_MESH))
    assert len(mesh.vertices) > 0 and len(mesh.triangles) > 0
    objects = json.loads((run_dir / layout.OPTIMIZE_OBJECTS).read_text())
    assert objects["format"] == "daaam.optimize.objects" and objects["objects"]
    graph = SceneGraph.from_dict(json.loads((run_dir / layout.SCENE_GRAPH).read_text()))
    assert graph.objects and graph.places and len(graph.regions) >= 2
    for name in EXPORTS:
        assert (run_dir / layout.EXPORT_DIR / name).stat().st_size > 0, name


def test_run_json_marks_every_stage_complete_with_timings(run_dir: Path):
    ledger = json.loads((run_dir / layout.RUN_JSON).read_text())
    assert ledger["format"] == "daaam-run"
    for stage in layout.STAGES:
        rec = ledger["stages"][stage]
        assert rec["status"] == "complete", stage
        assert rec["seconds"] > 0 and rec["started_unix"] > 0, stage
        assert rec["fingerprint"] and rec["outputs"], stage
        assert all((run_dir / rel).exists() for rel in rec["outputs"]), stage
    starts = [ledger["stages"][s]["started_unix"] for s in layout.STAGES]
    assert starts == sorted(starts)


# -- exports --------------------------------------------------------------------------------

def test_scene_graph_json_validates_against_documented_schema(run_dir: Path, schema: dict):
    exported = json.loads((run_dir / layout.EXPORT_DIR / "scene_graph.json").read_text())
    assert _validate(schema, exported) == []
    assert all("feature" not in o for o in exported["objects"])  # export.json_features is off
    full = json.loads((run_dir / layout.SCENE_GRAPH).read_text())
    assert _validate(schema, full) == []
    assert any(o.get("feature") for o in full["objects"])
    # the schema is strict: what to_dict writes is exactly what it documents
    broken = json.loads(json.dumps(exported))
    broken["objects"][0]["position_xyz"] = broken["objects"][0]["position_xyz"][:2]
    broken["places"][0]["colour"] = "grey"
    errors = _validate(schema, broken)
    assert len(errors) == 2 and any("objects/0/position_xyz" in e for e in errors)


def test_schema_covers_nullable_and_dynamic_fields(schema: dict):
    from test_scene_graph import _graph

    graph = _graph()  # a dynamic person without region, regions without position, two placements
    for with_features in (True, False):
        assert _validate(schema, json.loads(json.dumps(graph.to_dict(with_features=with_features)))) == []


def _expected_edges(graph: dict) -> int:
    place_edges = {frozenset(e) for e in graph["place_edges"]}
    members = sum(len(r["place_ids"]) + len(r["object_ids"]) for r in graph["regions"])
    return len(place_edges) + members + max(0, len(graph["agent"]) - 1)


def test_graphml_opens_in_networkx_and_igraph_alike(run_dir: Path):
    import warnings

    import networkx as nx

    igraph = pytest.importorskip("igraph", reason="python-igraph is a test dependency")
    graph = json.loads((run_dir / layout.EXPORT_DIR / "scene_graph.json").read_text())
    path = run_dir / layout.EXPORT_DIR / "scene_graph.graphml"
    nxg = nx.read_graphml(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # igraph: the 'id' data attribute shadows the node ids
        ig = igraph.Graph.Read_GraphML(str(path))
    nodes = len(graph["objects"]) + len(graph["places"]) + len(graph["regions"]) + len(graph["agent"])
    assert nxg.number_of_nodes() == ig.vcount() == nodes
    assert nxg.number_of_edges() == ig.ecount() == _expected_edges(graph)
    obj = graph["objects"][0]
    node = nxg.nodes[f"object:{obj['id']}"]
    assert node["layer"] == "object" and node["description"] == obj["description"]
    assert json.loads(node["position_xyz"]) == pytest.approx(obj["position_xyz"])
    kinds = {d["kind"] for _, _, d in nxg.edges(data=True)}
    assert kinds == {"traversable", "region_place", "region_object", "trajectory"}
    assert sorted(ig.vs["layer"]) == sorted(nx.get_node_attributes(nxg, "layer").values())


def test_spark_dsg_loads_with_expected_nodes(run_dir: Path):
    dsg = pytest.importorskip("spark_dsg")
    graph = json.loads((run_dir / layout.EXPORT_DIR / "scene_graph.json").read_text())
    loaded = dsg.DynamicSceneGraph.load(str(run_dir / layout.EXPORT_DIR / "scene_graph.sparkdsg.json"))
    nodes = len(graph["objects"]) + len(graph["places"]) + len(graph["regions"]) + len(graph["agent"])
    assert loaded.num_nodes() == nodes
    assert "TRAVERSABILITY" in loaded.layer_names
    obj = graph["objects"][0]
    attrs = loaded.get_node(dsg.NodeSymbol("O", obj["id"])).attributes
    assert attrs.metadata.get()["description"] == obj["description"]
    np.testing.assert_allclose(np.asarray(attrs.position).ravel(), obj["position_xyz"])
    a, b = graph["place_edges"][0]
    assert loaded.has_edge(dsg.NodeSymbol("t", a), dsg.NodeSymbol("t", b))


def test_png_is_a_png(run_dir: Path):
    from PIL import Image

    path = run_dir / layout.EXPORT_DIR / "scene_graph.png"
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(path) as img:
        assert img.width > 200 and img.height > 200


def test_search_json_on_the_produced_graph(run_dir: Path, daaam):
    rc, out, err = daaam("search", run_dir, "a red chair", "--json", "--top-k", "3")
    assert rc == 0, err
    results = json.loads(out)
    assert 1 <= len(results) <= 3
    graph = json.loads((run_dir / layout.SCENE_GRAPH).read_text())
    ids = {o["id"] for o in graph["objects"]}
    assert all(r["id"] in ids and r["description"] for r in results)


def test_unknown_export_format_is_refused(run_dir: Path, daaam):
    rc, _, err = daaam("export", run_dir, "--format", "obj")
    assert rc == 2
    line = _one_line_error(err)
    assert "obj" in line and "json" in line and "spark-dsg" in line


@pytest.fixture(scope="module")
def viewer_run(run_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the run with its Rerun and Foxglove files (every 50th frame as an image)."""
    import shutil

    pytest.importorskip("rerun", reason="rerun-sdk is a test dependency (the rerun extra)")
    pytest.importorskip("foxglove", reason="foxglove-sdk is a test dependency (the foxglove extra)")
    copy = tmp_path_factory.mktemp("viewers") / "run"
    shutil.copytree(run_dir, copy)
    rc, err = _cli("export", copy, "--format", "rrd,mcap,render", "--rrd-images", "50")
    assert rc == 0, err
    return copy


def _recording_span_s(run: Path, graph: dict) -> tuple[float, float]:
    from daaam_cli.artifacts.frames import read_poses

    stamps, _ = read_poses(run / layout.FRAMES)
    return (stamps.min() - graph["time_origin_ns"]) / 1e9, (stamps.max() - graph["time_origin_ns"]) / 1e9


def _box_center(o: dict) -> np.ndarray:
    return (np.asarray(o["bbox_min_xyz"]) + np.asarray(o["bbox_max_xyz"])) / 2


def test_rrd_reads_back_with_rerun(viewer_run: Path):
    from rerun.chunk import RrdReader

    graph = json.loads((viewer_run / layout.SCENE_GRAPH).read_text())
    rows: dict[str, dict[str, list]] = {}
    times: list[float] = []
    for chunk in RrdReader(viewer_run / layout.EXPORT_DIR / "scene_graph.rrd").stream():
        batch = chunk.to_record_batch()
        cols = rows.setdefault(chunk.entity_path, {})
        for name in batch.schema.names:
            cols.setdefault(name, []).extend(batch.column(name).to_pylist())
        if "time" in batch.schema.names:
            times += [t.total_seconds() for t in batch.column("time").to_pandas()]
    for path in ("/world/mesh", "/world/places", "/world/regions", "/world/trajectory", "/world/camera",
                 "/world/camera/image", "/world/camera/image/objects"):
        assert path in rows, f"{path} missing from the .rrd ({sorted(rows)[:20]})"
    assert len(rows["/world/camera"]["Transform3D:translation"]) == NUM_FRAMES
    assert len(rows["/world/camera/image"]["EncodedImage:blob"]) == NUM_FRAMES // 50
    objects = {p for p in rows if re.fullmatch(r"/world/objects/\d+", p)}
    assert objects == {f"/world/objects/{o['id']}" for o in graph["objects"]}
    for o in graph["objects"]:
        cols = rows[f"/world/objects/{o['id']}"]
        centers = [c[0] for c in cols.get("Boxes3D:centers", []) if c]
        assert centers, o["id"]
        if not o["dynamic"]:  # boxes stay put, once per observation interval
            assert len(centers) == len(o["observation_timeline"])
            assert np.abs(np.asarray(centers) - _box_center(o)).max() < 1e-3
        size = np.asarray(cols["Boxes3D:half_sizes"][0][0]) * 2
        assert np.abs(size - (np.asarray(o["bbox_max_xyz"]) - np.asarray(o["bbox_min_xyz"]))).max() < 1e-3
        label = cols["Boxes3D:labels"][0][0]
        assert label == o["class_name"] if o["class_name"] else label.split()[-1] in o["description"]
        assert len(label.split()) <= 5 and label.split()[-1] not in ("and", "a", "the")
        assert cols["description"][0] == [o["description"]]
    start, end = _recording_span_s(viewer_run, graph)
    assert abs(min(times) - start) < 1e-3 and abs(max(times) - end) < 1e-3


def test_mcap_reads_back_with_foxglove_schemas(viewer_run: Path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    graph = json.loads((viewer_run / layout.SCENE_GRAPH).read_text())
    schemas: dict[str, str] = {}
    entities: dict[str, list] = {}
    deleted: set[str] = set()
    with open(viewer_run / layout.EXPORT_DIR / "scene_graph.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        stats = reader.get_summary().statistics
        for schema, channel, _, msg in reader.iter_decoded_messages():
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            schemas[channel.topic] = schema.name
            if channel.topic == "/daaam/objects":
                for e in msg.entities:
                    entities.setdefault(e.id, []).append(e)
                deleted.update(d.id for d in msg.deletions)
    assert schemas == {"/daaam/mesh": "foxglove.SceneUpdate", "/daaam/objects": "foxglove.SceneUpdate",
                       "/daaam/places": "foxglove.SceneUpdate", "/daaam/regions": "foxglove.SceneUpdate",
                       "/daaam/trajectory": "foxglove.SceneUpdate", "/tf": "foxglove.FrameTransform",
                       "/camera/calibration": "foxglove.CameraCalibration",
                       "/camera/image/compressed": "foxglove.CompressedImage"}
    assert set(entities) == {f"object/{o['id']}" for o in graph["objects"]} == deleted
    for o in graph["objects"]:
        shown = entities[f"object/{o['id']}"]
        if not o["dynamic"]:
            assert len(shown) == len(o["observation_timeline"])
            p = shown[0].cubes[0].pose.position
            assert np.abs(np.array([p.x, p.y, p.z]) - _box_center(o)).max() < 1e-3
        meta = {kv.key: kv.value for kv in shown[0].metadata}
        assert meta["description"] == o["description"]
    start, end = _recording_span_s(viewer_run, graph)
    origin = graph["time_origin_ns"]
    assert abs(stats.message_start_time - origin - start * 1e9) < 1e6
    assert abs(stats.message_end_time - origin - end * 1e9) < 2e6  # an object's deletion lands 1 ns after its end


def test_render_is_a_3d_picture_of_the_scene(viewer_run: Path):
    import cv2

    img = cv2.imread(str(viewer_run / layout.EXPORT_DIR / "scene_graph_3d.png"))
    assert img is not None and img.shape == (800, 1280, 3)
    backdrop = np.abs(img.astype(int) - img[:1, :1].astype(int)).sum(axis=2) < 12
    assert backdrop.mean() < 0.8  # the mesh and the boxes cover a good part of the picture
    assert len(np.unique(img.reshape(-1, 3) // 32, axis=0)) > 20  # shaded and coloured, not flat


def test_viewer_export_without_its_extra_says_which(run_dir: Path, daaam, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "rerun", None)  # as if rerun-sdk were not installed
    rc, _, err = daaam("export", run_dir, "--format", "rrd")
    assert rc == 2 and "daaam[rerun]" in _one_line_error(err)
    monkeypatch.setitem(sys.modules, "foxglove", None)
    rc, _, err = daaam("export", run_dir, "--format", "mcap")
    assert rc == 2 and "daaam[foxglove]" in _one_line_error(err)
    assert not (run_dir / layout.EXPORT_DIR / "scene_graph.rrd").exists()


def _stage_status(run: Path, stage: str) -> str | None:
    try:
        return json.loads((run / layout.RUN_JSON).read_text())["stages"][stage]["status"]
    except (OSError, ValueError, KeyError):
        return None


def _differing_files(a: Path, b: Path) -> list[str]:
    """Files of two run folders whose bytes differ once each folder's own path is replaced."""
    def files(root: Path) -> set[str]:
        return {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}

    out = sorted(files(a) ^ files(b))
    for name in sorted(files(a) & files(b)):
        x = (a / name).read_bytes().replace(str(a).encode(), b"RUN")
        y = (b / name).read_bytes().replace(str(b).encode(), b"RUN")
        if x != y:
            out.append(name)
    return out


# timings and peak memory; the ledger and log also hold start times and commands, config.yaml the workers
_VOLATILE = {"run.json", "run.log", "config.yaml", "ingest/summary.json", "map/summary.json", "describe/summary.json", "optimize/summary.json",
             "cluster/summary.json", "export/summary.json"}


def test_a_run_killed_mid_stage_and_run_again_ends_with_the_same_graph(run_dir: Path, sim_dir: Path, tmp_path):
    """SIGKILL while map runs, again while describe runs; the third ``daaam run`` finishes the job.
    Every artifact is the one of the uninterrupted run, byte for byte (but for paths and
    timings), and these runs do all their work with one worker where that one used two."""
    import signal
    import subprocess
    import sys
    import time

    run = tmp_path / "killed"
    cmd = [sys.executable, "-m", "daaam_cli", "run", str(sim_dir / "recording.mcap"), "--out", str(run),
           "--set", "runtime.workers=1"]
    for stage in ("map", "describe"):
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 300
            while _stage_status(run, stage) != "running":
                assert proc.poll() is None, f"the run ended before {stage} started"
                assert time.monotonic() < deadline, f"{stage} never started"
                time.sleep(0.05)
            time.sleep(0.5)  # well inside the stage
            assert proc.poll() is None, f"{stage} finished within 0.5 s: the kill would land elsewhere"
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
        assert _stage_status(run, stage) == "running", "the killed stage stays unfinished"
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert re.search(r"ingest\s+up to date", done.stderr), "finished stages are not redone"
    resumed = json.loads((run / layout.EXPORT_DIR / "scene_graph.json").read_text())
    assert resumed["metadata"]["source_run"] == str(run)
    assert [f for f in _differing_files(run_dir, run) if f not in _VOLATILE] == []


# -- reruns (these rewrite the run directory: keep them after the readers above) --------------

def test_rerun_is_a_no_op_then_force_reruns(run_dir: Path, sim_dir: Path, schema: dict, daaam):
    before = json.loads((run_dir / layout.RUN_JSON).read_text())["stages"]
    rc, _, err = daaam("run", sim_dir / "recording.mcap", "--out", run_dir)
    assert rc == 0, err
    for stage in layout.STAGES:
        assert re.search(rf"{stage}\s+up to date", err), f"{stage} was not up to date:\n{err}"
    after = json.loads((run_dir / layout.RUN_JSON).read_text())["stages"]
    assert {s: r["started_unix"] for s, r in after.items()} == {s: r["started_unix"] for s, r in before.items()}

    rc, _, err = daaam("run", sim_dir / "recording.mcap", "--out", run_dir, "--force")
    assert rc == 0, err
    assert "up to date" not in err
    forced = json.loads((run_dir / layout.RUN_JSON).read_text())["stages"]
    for stage in layout.STAGES:
        assert forced[stage]["status"] == "complete"
        assert forced[stage]["started_unix"] > before[stage]["started_unix"], stage
        assert forced[stage]["fingerprint"] == before[stage]["fingerprint"], stage
    assert _validate(schema, json.loads((run_dir / layout.EXPORT_DIR / "scene_graph.json").read_text())) == []


# -- errors ---------------------------------------------------------------------------------

def test_map_without_ingest_names_the_command_to_run(tmp_path: Path, daaam):
    run = tmp_path / "run"
    run.mkdir()
    rc, _, err = daaam("map", run)
    assert rc == 2
    line = _one_line_error(err)
    assert "ingest" in line and "daaam ingest" in line


def test_describe_before_map_names_the_command_to_run(tmp_path: Path, daaam):
    src = _write_7scenes(tmp_path / "scene", depth_mm=1500)
    run = tmp_path / "run"
    rc, _, err = daaam("ingest", src, "--out", run)
    assert rc == 0, err
    rc, _, err = daaam("describe", run)
    assert rc == 2
    line = _one_line_error(err)
    assert f"daaam map {run}" in line


def test_frames_without_valid_depth_fail_the_map_clearly(tmp_path: Path, daaam):
    src = _write_7scenes(tmp_path / "scene", depth_mm=0)
    run = tmp_path / "run"
    rc, _, err = daaam("ingest", src, "--out", run)
    assert rc == 0, err
    rc, _, err = daaam("map", run)
    assert rc == 2
    line = _one_line_error(err)
    assert "valid depth" in line and "4 frames" in line
    ledger = json.loads((run / layout.RUN_JSON).read_text())
    assert ledger["stages"]["map"]["status"] == "failed"


# -- the oracle segmenter -------------------------------------------------------------------

def test_oracle_fragments_cover_the_visible_objects(sim_dir: Path, tmp_path: Path, daaam):
    run = tmp_path / "oracle"
    rc, _, err = daaam("ingest", sim_dir / "recording.mcap", "--out", run)
    assert rc == 0, err
    rc, _, err = daaam("map", run, "--segmenter", "oracle")
    assert rc == 0, err
    gt = json.loads((sim_dir / "ground_truth.json").read_text())
    frags = read_table(run / layout.MAP_FRAGMENTS, mt.FRAG_FORMAT, mt.MAJOR, columns=["gt_id"])
    frag_gt = frags.column("gt_id").to_pylist()
    assert frag_gt and all(g > 0 for g in frag_gt)  # every oracle fragment is a GT object
    # objects in view for at least 1 s (10 frames at 10 Hz); the walking person is not a static object to cover
    visible = {o["id"] for o in gt["objects"] if o["visible_frames"] >= 10 and o["class"] != "person"}
    assert len(visible) >= 8
    covered = visible & set(frag_gt)
    assert len(covered) / len(visible) >= 0.9, f"not covered: {sorted(visible - covered)}"


def test_every_fragment_gets_descriptions_and_features(run_dir: Path):
    frags = read_table(run_dir / layout.MAP_FRAGMENTS, mt.FRAG_FORMAT, mt.MAJOR)
    from daaam_cli.describe import stage as ds

    desc = read_table(run_dir / layout.DESCRIBE_DESCRIPTIONS, ds.DESC_FORMAT, ds.MAJOR)
    assert set(frags.column("fragment_id").to_pylist()) == set(desc.column("fragment_id").to_pylist())
    feats = desc.column("feature").to_pylist()
    assert all(len(f) == 384 and abs(np.linalg.norm(f) - 1) < 1e-3 for f in feats)
    assert all(t.strip() for t in desc.column("text").to_pylist())
    sel = read_table(run_dir / layout.DESCRIBE_SELECTIONS, ds.SEL_FORMAT, ds.MAJOR)
    # each (window, fragment) described exactly once, from a frame where it was observed
    pairs = list(zip(sel.column("window_index").to_pylist(), sel.column("fragment_id").to_pylist(), strict=True))
    assert len(pairs) == len(set(pairs)) == desc.num_rows
    obs = read_table(run_dir / layout.MAP_OBSERVATIONS, mt.OBS_FORMAT, mt.MAJOR)
    seen = set(zip(obs.column("frame_index").to_pylist(), obs.column("fragment_id").to_pylist(), strict=True))
    assert all(p in seen for p in zip(sel.column("frame_index").to_pylist(), sel.column("fragment_id").to_pylist(),
                                      strict=True))


def test_region_summaries_come_from_the_configured_llm(run_dir: Path, tmp_path: Path, daaam):
    import shutil

    from fake_llm_server import FakeLLMServer, content

    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    graph = SceneGraph.from_dict(json.loads((run / layout.SCENE_GRAPH).read_text()))
    replies = [content('{"name": "kitchen", "summary": "A kitchen with a table and mugs."}')
               for _ in graph.regions]
    with FakeLLMServer(replies) as server:
        rc, _, err = daaam("cluster", run, "--force", "--set", f"query.base_url={server.base_url}")
        assert rc == 0, err
        prompts = [r["messages"][0]["content"] for r in server.requests]
    after = SceneGraph.from_dict(json.loads((run / layout.SCENE_GRAPH).read_text()))
    assert len(prompts) == len(after.regions) >= 1
    assert all(r.name == "kitchen" and r.description.startswith("A kitchen") for r in after.regions)
    assert any(o.description in prompts[0] for o in after.objects)


def test_without_detector_weights_the_run_warns_records_it_and_goes_on(run_dir: Path, tmp_path: Path, daaam,
                                                                       monkeypatch):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(run_dir, run)
    monkeypatch.setenv("DAAAM_MODEL_DIR", str(tmp_path / "no_models"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "no_cache"))
    rc, _, err = daaam("describe", run, "--force")
    assert rc == 0, err
    flat = " ".join(err.split())  # the log wraps long lines (here: a temporary path) anywhere
    assert "no object classes" in flat and "daaam models fetch yolox-nano" in flat
    record = json.loads((run / "run.json").read_text())["stages"]["describe"]["result"]["detector"]
    assert record["ran"] is False and "yolox-nano" in record["reason"]
    rc, _, err = daaam("optimize", run, "--force")
    assert rc == 0, err
    # a wrong model file named explicitly is an error of one line, and the describe artifacts stay
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    before = (run / "describe" / "descriptions.parquet").read_bytes()
    rc, _, err = daaam("describe", run, "--force", "--set", f"describe.detector.model_path={bad}")
    assert rc == 2 and "bad.onnx" in err and len(err.strip().splitlines()) == 1
    assert (run / "describe" / "descriptions.parquet").read_bytes() == before
