"""Live view cost: `daaam realtime --view foxglove` (with a viewer subscribed from another process) against the
same replay without a view, in the same invocation. Targets: drop rate and map ms/frame within 10 %.

Simulates one recording (small preset), then alternates runs without and with the view (``--repeats``
each, at the sensor rate, frames dropped when the mapper falls behind) and prints each run's figures
and the ratios of the medians.

    .venv/bin/python benchmarks/bench_view.py [--width 640 --height 480 --duration 20 --repeats 2]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

from daaam_cli.cli.main import main as daaam  # noqa: E402


def run(*args: object) -> None:
    rc = daaam([str(a) for a in args])
    if rc:
        sys.exit(f"daaam {args[0]} failed (exit {rc})")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def client(port: int, counts_path: Path) -> None:
    """A viewer in its own process: subscribe to every channel and count the messages per topic
    until the server goes away, then write the counts."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None)
            break
        except OSError:
            time.sleep(0.05)
    else:
        return
    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    with ws:
        while True:
            try:
                msg = ws.recv()
            except ConnectionClosed:
                break
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "advertise":
                    topics.update({c["id"]: c["topic"] for c in m["channels"]})
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                        {"id": c["id"], "channelId": c["id"]} for c in m["channels"]]}))
            elif msg[0] == 1:
                (sub,) = struct.unpack_from("<I", msg, 1)
                counts[topics[sub]] = counts.get(topics[sub], 0) + 1
    counts_path.write_text(json.dumps(counts))


def replay(rec: Path, out: Path, view: bool) -> dict:
    args: list[object] = ["realtime", rec, "--out", out]
    counts: dict[str, int] = {}
    viewer = None
    counts_path = out.with_suffix(".counts.json")
    if view:
        port = free_port()
        args += ["--view", "foxglove", "--view-port", port]
        viewer = subprocess.Popen([sys.executable, __file__, "--client", str(port), str(counts_path)])
    run(*args)
    if viewer is not None:
        viewer.wait(30)
        counts = json.loads(counts_path.read_text()) if counts_path.is_file() else {}
    summary = json.loads((out / "realtime.json").read_text())
    report = summary["realtime"]
    return {"drop_pct": 100 * report["frames_dropped"] / max(1, report["frames_in"]),
            "map_ms": report["map_ms_per_frame_median"], "map_p95": report["map_ms_per_frame_p95"],
            "received": counts, "view": summary.get("view")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--client", nargs=2, metavar=("PORT", "COUNTS_JSON"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.client:
        client(int(args.client[0]), Path(args.client[1]))
        return
    rows: dict[bool, list[dict]] = {False: [], True: []}
    with tempfile.TemporaryDirectory(prefix="daaam_view_") as tmp:
        work = Path(tmp)
        run("sim", "--out", work / "sim", "--seed", args.seed, "--preset", "small", "--duration", args.duration,
            "--width", args.width, "--height", args.height)
        rec = work / "sim" / "recording.mcap"
        for k in range(args.repeats):
            for view in (False, True):  # alternate, so drift in the machine's speed hits both alike
                rows[view].append(replay(rec, work / f"rt_{int(view)}_{k}", view))
    print(f"\nlive view cost · sim small {args.width}×{args.height}, {args.duration:g} s at 10 Hz, "
          f"{args.repeats} runs each")
    for view in (False, True):
        for r in rows[view]:
            extra = ""
            if view:
                extra = (f", client got {r['received'].get('/tf', 0)} camera poses and "
                         f"{r['received'].get('/daaam/objects', 0)} object updates")
            print(f"  {'view   ' if view else 'no view'}: dropped {r['drop_pct']:5.1f} %, map {r['map_ms']:6.1f} ms/frame "
                  f"median (p95 {r['map_p95']:.1f}){extra}")
    med = {v: (statistics.median(r["drop_pct"] for r in rows[v]), statistics.median(r["map_ms"] for r in rows[v]))
           for v in rows}
    print(f"  median drop rate: {med[False][0]:.1f} % → {med[True][0]:.1f} % with the view "
          f"({med[True][0] - med[False][0]:+.1f} points)")
    print(f"  median map ms/frame: {med[False][1]:.1f} → {med[True][1]:.1f} "
          f"(ratio view / no view = {med[True][1] / med[False][1]:.3f}; target ≤ 1.10)")


if __name__ == "__main__":
    main()
