"""Human output of the query commands (tables on stdout) and their shared argument handling."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from daaam_cli.cli.console import out


def run_dir_of(run_or_file: Path) -> Path | None:
    """The run directory of RUN or of RUN/cluster/scene_graph.json (for its saved config), else None."""
    p = Path(run_or_file)
    if p.is_dir():
        return p
    if p.parent.name == "cluster":
        return p.parent.parent
    return None


def print_json(data: Any) -> None:
    import typer

    typer.echo(json.dumps(data, indent=2))


def _xyz(v: Any) -> str:
    return "-" if v is None else "[" + ", ".join(f"{float(x):.2f}" for x in v) + "]"


def _timeline(rows: list[list[float]], limit: int = 3) -> str:
    parts = [f"{s:.1f}–{e:.1f}" for s, e in rows[:limit]]
    if len(rows) > limit:
        parts.append(f"… (+{len(rows) - limit})")
    return ", ".join(parts) or "-"


def _title(what: str, at_s: float | None, count: int) -> str:
    when = f" · memory at {at_s:g} s" if at_s is not None else ""
    return f"{what} · {count} result{'s' if count != 1 else ''}{when}"


def print_objects(results: list[dict[str, Any]], what: str, at_s: float | None) -> None:
    from rich.markup import escape
    from rich.table import Table

    has_score = any("score" in r for r in results)
    table = Table(title=_title(what, at_s, len(results)), show_lines=False)
    table.add_column("id", justify="right")
    table.add_column("score" if has_score else "dist (m)", justify="right")
    table.add_column("description", overflow="fold", ratio=3)
    table.add_column("position (m)", no_wrap=True)
    table.add_column("region", justify="right")
    table.add_column("seen (s from start)", overflow="fold", ratio=1)
    for r in results:
        metric = r.get("score") if has_score else r.get("distance_m")
        desc = r["description"] + (" [dynamic]" if r.get("dynamic") else "")
        if len(r.get("placements") or []) > 1:
            desc += f" [moved {len(r['placements']) - 1}×]"
        if r.get("gone_since_s") is not None:
            desc += f" [gone since {r['gone_since_s']:.1f} s]"
        table.add_row(str(r["id"]), "-" if metric is None else f"{metric:.3f}", escape(desc), _xyz(r["position_xyz"]),
                      "-" if r.get("region_id") is None else str(r["region_id"]), _timeline(r["observation_timeline"]))
    out.print(table)


def print_regions(results: list[dict[str, Any]], at_s: float | None) -> None:
    from rich.table import Table

    table = Table(title=_title("regions", at_s, len(results)))
    for name, justify in (("id", "right"), ("name", "left"), ("description", "left"), ("objects", "right"),
                          ("places", "right"), ("centre (m)", "left"), ("visits (enter–exit s)", "left"),
                          ("time spent (s)", "right")):
        table.add_column(name, justify=justify, overflow="fold")  # type: ignore[arg-type]
    for r in results:
        visits = [[v["enter_s"], v["exit_s"]] for v in r["visits"]]
        table.add_row(str(r["id"]), r["name"], r["description"], str(r["num_objects"]), str(r["num_places"]),
                      _xyz(r["position_xyz"]), _timeline(visits), f"{r['time_spent_s']:.1f}")
    out.print(table)


def print_trajectory(results: list[dict[str, Any]], at_s: float | None) -> None:
    from rich.table import Table

    table = Table(title=_title("agent trajectory", at_s, len(results)))
    table.add_column("t (s from start)", justify="right")
    table.add_column("position (m)")
    table.add_column("heading (deg)", justify="right")
    for r in results:
        table.add_row(f"{r['t_s']:.2f}", _xyz(r["position_xyz"]), f"{r['heading_deg']:.1f}")
    out.print(table)


def format_answer(answer: dict[str, Any] | None) -> str:
    if answer is None:
        return "(no answer)"
    value = answer["answer"]
    if answer["type"] == "position":
        return _xyz(value) + " m"
    if answer["type"] == "time":
        return f"{float(value):.2f} s from start"
    if answer["type"] == "duration":
        return f"{float(value):.2f} s ({float(value) / 60:.2f} min)"
    return str(value)


def print_query_result(doc: dict[str, Any], saved_to: Path) -> None:
    from rich.text import Text

    from daaam_cli.cli.console import console

    answer = doc["answer"]
    kind = answer["type"] if answer else doc.get("expected_type") or "-"
    out.print(Text.assemble(("answer ", "bold"), (f"({kind}): ", "bold"), format_answer(answer)))
    if answer and answer.get("reasoning"):
        out.print(Text.assemble(("reasoning: ", "dim"), answer["reasoning"]))
    calls = [t for t in doc["trace"] if "tool" in t and t["tool"] != "answer"]
    errors = sum(1 for t in calls if "error" in t)
    usage = doc.get("usage") or {}
    tokens = usage.get("total_tokens")
    console.print(f"{len(calls)} tool call{'s' if len(calls) != 1 else ''}"
                  + (f" ({errors} failed)" if errors else "") + f", {doc['steps']} model turn"
                  + ("s" if doc["steps"] != 1 else "") + (f", {tokens} tokens" if tokens is not None else "")
                  + f"; trace saved to {saved_to}")


def print_memory_metrics(doc: dict[str, Any]) -> None:
    from rich.table import Table

    m = doc["metrics"]

    def f(key: str, digits: int = 3, pct: bool = False) -> str:
        v = m.get(key)
        if v is None:
            return "-"
        return f"{100 * v:.1f} %" if pct else f"{v:.{digits}f}"

    s = doc["settings"]
    table = Table(title=f"memory vs ground truth · match ≤ {s['match_radius_m']:g} m · GT objects visible ≥ "
                        f"{s['min_visible_s']:g} s")
    table.add_column("metric")
    table.add_column("value", justify="right")
    rows = [
        ("objects (GT considered / graph / matched)",
         f"{m['num_gt_considered']} / {m['num_graph_objects']} / {m['num_matched']}"),
        ("recall", f("recall", pct=True)), ("precision", f("precision", pct=True)),
        ("position error median / mean (m)", f"{f('position_error_median_m')} / {f('position_error_mean_m')}"),
        ("first-seen error median / mean / p90 (s)",
         f"{f('first_seen_error_median_s', 2)} / {f('first_seen_error_mean_s', 2)} / {f('first_seen_error_p90_s', 2)}"),
        ("last-seen error median / mean / p90 (s)",
         f"{f('last_seen_error_median_s', 2)} / {f('last_seen_error_mean_s', 2)} / {f('last_seen_error_p90_s', 2)}"),
        ("colour named in the description (matched)", f("colour_accuracy", pct=True)),
        ("size error median (m, mean over axes)", f("size_error_median_m")),
        ("graph objects with a class", f"{m.get('objects_with_class', 0)} ({f('objects_with_class_share', pct=True)})"),
        ("class right (matched, COCO-named GT classes)", f("class_accuracy", pct=True)),
        ("counting accuracy (classes exact)", f("counting_accuracy", pct=True)),
        ("counting mean abs error", f("counting_mean_abs_error", 2)),
    ]
    for k in s["retrieval_k"]:
        rows.append((f"retrieval top-{k} (all / matched GT)",
                     f"{f(f'retrieval_top{k}', pct=True)} / {f(f'retrieval_top{k}_matched', pct=True)}"))
    reg = doc.get("regions") or {}
    if reg.get("purity") is not None:
        rows.append(("regions: purity vs GT rooms", f"{100 * reg['purity']:.1f} % ({reg['regions']} regions, "
                     f"{reg['rooms_recovered']} of {reg['rooms']} rooms recovered)"))
    for mv in doc.get("moved_objects") or []:
        found = sum(1 for p in mv["placements"] if p.get("found"))
        rows.append((f"moved {mv['class']} #{mv['gt_id']}: positions remembered",
                     f"{found} of {len(mv['placements'])}"))
    lt = doc.get("longterm") or {}
    if lt.get("static_objects"):
        def sec(key: str) -> str:
            return "-" if lt.get(key) is None else f"{lt[key]:.1f}"
        share = "-" if lt["duplicated_share"] is None else f"{100 * lt['duplicated_share']:.1f} %"
        nodes = "-" if lt["nodes_per_found_object"] is None else f"{lt['nodes_per_found_object']:.2f}"
        def pair(key: str, pct: bool = False) -> str:
            shown = [lt.get(f"{key}_assigned"), lt.get(f"ground_truth_{key}")]
            return " / ".join("-" if v is None else f"{100 * v:.1f} %" if pct else f"{v:.2f}" for v in shown)
        rows += [
            ("static objects: found / with duplicates", f"{lt['found']} of {lt['static_objects']} / {share}"),
            ("graph nodes per found static object", nodes),
            ("  with duplicates: nearest-object count / a perfect memory's", pair("duplicated_share", pct=True)),
            ("  nodes per found: nearest-object count / a perfect memory's", pair("nodes_per_found_object")),
            ("first-seen error median / p90 (s, nearest node)",
             f"{sec('first_seen_error_median_s')} / {sec('first_seen_error_p90_s')}"),
            ("last-seen error median / p90 (s, nearest node)",
             f"{sec('last_seen_error_median_s')} / {sec('last_seen_error_p90_s')}"),
        ]
        def said(known: bool | None) -> str:
            return "never in memory" if known is None else ("yes" if known else "no")

        if lt.get("event_rows"):
            rows.append(("events known: count / nearest-object count / a perfect memory's",
                         f"{lt['events_known']} / {lt.get('events_known_assigned', '-')} / "
                         f"{lt.get('events_known_by_ground_truth', '-')} of {lt['events']}"))
        for ev in lt.get("event_rows") or []:
            rows.append((f"{ev['type']} #{ev['object_id']} at {ev['t_s']:.1f} s: known at the end",
                         f"{said(ev['known'])} · nearest-object count: {said(ev.get('known_assigned'))}"
                         + ("" if ev.get("knowable", True) else " · not knowable under the count")))
    for name, value in rows:
        table.add_row(name, value)
    out.print(table)
    if doc["counting"]:
        counts = Table(title="counting per class")
        for name in ("class", "ground truth", "graph", "ok"):
            counts.add_column(name, justify="left" if name == "class" else "right")
        for cls, c in doc["counting"].items():
            counts.add_row(cls, str(c["ground_truth"]), str(c["predicted"]), "✓" if c["correct"] else "✗")
        out.print(counts)


def print_eval_run(doc: dict[str, Any]) -> None:
    from daaam_cli.cli.console import console

    run = doc["run"]
    extra = doc["extra"]
    console.print(f"{run['num_questions']} questions, {run['num_failed']} failed agent calls, "
                  f"{run['usage'].get('total_tokens', 0)} tokens, {run['elapsed_s']:.1f} s; model {run['model']}")
    if extra.get("text_match_accuracy") is not None:
        console.print(f"text answers (outside the daaam protocol): {100 * extra['text_match_accuracy']:.1f} % match "
                      f"(n={extra['num_text_match']})")
