"""``daaam eval run``: the query agent over a NaVQA / OC-NaVQA question set, scored as DAAAM scores it.

For every question the agent answers with the memory cut to the question's time
(DAAAM's temporal filtering): the current time comes from the question's "The current
time is … seconds from start" prefix, else from ``current_time − start_time`` (Unix
seconds, OC-NaVQA / ``daaam sim`` layout), else ``end_time − start_time``, else
``current_time`` − the graph's ``time_origin_ns``. The agent is told the annotated answer
type (DAAAM's ``RESPONSE_TYPES``) unless ``answer_type_given`` is off, and answers in
DAAAM's units (time = seconds from start, duration = seconds), so the answers are scored
with :mod:`daaam_cli.evaluate.navqa`'s ``daaam`` protocol.

Outputs (written after every question, atomically): ``predictions.json`` (readable by
``daaam eval navqa --protocol daaam``), ``traces.json`` (answer, reasoning, tool trace and
token usage per question) and ``metrics.json``.
"""

from __future__ import annotations

import json
import logging
import re
import time
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from daaam_cli.artifacts.atomic import write_json_atomic
from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.errors import EndpointError, InputError
from daaam_cli.evaluate import navqa
from daaam_cli.query.agent import ChatClient, build_prompt, question_time_s, resolve_endpoint, run_agent
from daaam_cli.query.config import QueryConfig
from daaam_cli.query.tools import EmbedFn

log = logging.getLogger(__name__)

RUN_FORMAT = "daaam.eval.run"
RUN_SCHEMA_VERSION = 1
MAX_CONSECUTIVE_FAILURES = 3
_NUMBER_WORDS = {w: i for i, w in enumerate(
    "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen sixteen "
    "seventeen eighteen nineteen twenty".split())}


def _raw_items(path: Path) -> dict[str, dict[str, Any]]:
    doc = json.loads(Path(path).read_text(encoding="utf-8"))  # already validated by navqa.load_questions
    return {item["id"]: item for item in doc["data"]}


def question_at_s(q: navqa.Question, item: dict[str, Any], graph: SceneGraph) -> float | None:
    """The question's current time in seconds from start (see the module docstring)."""
    t = question_time_s(q.question)
    if t is not None:
        return t

    def num(key: str) -> float | None:
        value = item.get(key)
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None

    current, start, end = num("current_time"), num("start_time"), num("end_time")
    if current is not None and start is not None:
        return current - start
    if end is not None and start is not None:
        return end - start
    if current is not None and graph.time_origin_ns:
        return current - graph.time_origin_ns / 1e9
    return None


def _text_match(q: navqa.Question, answer: Any) -> bool | None:
    """Extra, outside the daaam protocol: a count equals the ground-truth count, or the ground-truth
    text occurs as whole words in the answer. None when the question has no text ground truth."""
    if q.type != "text" or not isinstance(answer, str):
        return None
    count = q.answers.get("count")
    if isinstance(count, int) and not isinstance(count, bool):
        tokens = re.findall(r"[a-z]+|\d+", answer.lower())
        numbers = [int(t) if t.isdigit() else _NUMBER_WORDS[t] for t in tokens if t.isdigit() or t in _NUMBER_WORDS]
        return bool(numbers) and numbers[0] == count
    texts = q.answers.get("text")
    if not isinstance(texts, list) or not texts or not isinstance(texts[0], str) or not texts[0].strip():
        return None
    return re.search(r"\b" + re.escape(texts[0].strip().lower()) + r"\b", answer.lower()) is not None


def iter_questions(questions_path: Path, limit: int | None) -> tuple[list[navqa.Question], dict[str, dict]]:
    questions = navqa.load_questions([Path(questions_path)])
    if not questions:
        raise InputError(f"question file '{questions_path}' holds no questions")
    if limit is not None:
        if limit < 1:
            raise InputError(f"--limit must be at least 1, found {limit}")
        questions = questions[:limit]
    items: dict[str, dict] = {}
    for file in navqa.question_files(Path(questions_path)):
        items.update(_raw_items(file))
    return questions, items


def run_question_set(graph: SceneGraph, questions_path: Path, embed: EmbedFn, cfg: QueryConfig, out_dir: Path, *,
                     limit: int | None = None, answer_type_given: bool = True, temporal_filtering: bool = True,
                     client: ChatClient | None = None, producer: str = "", scene_graph: str = "",
                     progress: Callable[[Iterator[Any], str, int], Iterator[Any]] | None = None) -> dict[str, Any]:
    """Answer every question (up to ``limit``), score with the daaam protocol, write the outputs."""
    questions, items = iter_questions(questions_path, limit)
    client = client or ChatClient(resolve_endpoint(cfg))
    settings = navqa.ScoringSettings.for_protocol("daaam", answer_type_given, temporal_filtering)
    out_dir = Path(out_dir)
    pred_path, trace_path, metrics_path = (out_dir / n for n in ("predictions.json", "traces.json", "metrics.json"))
    answers: dict[str, dict[str, Any] | None] = {}
    traces: list[dict[str, Any]] = []
    scored_questions: list[navqa.Question] = []
    usage: dict[str, int] = {}
    failures = 0
    started = time.monotonic()
    sequence = progress(iter(questions), "questions", len(questions)) if progress else iter(questions)
    for q in sequence:
        at_s = question_at_s(q, items.get(q.id, {}), graph)
        if navqa.CURRENT_TIME_PREFIX.search(q.question) is None and at_s is not None:
            # Score time answers against the same "current time" the agent was told.
            q = replace(q, question=build_prompt(graph, q.question, at_s, None))
        scored_questions.append(q)
        record: dict[str, Any] = {"id": q.id, "type": q.type, "at_s": at_s, "answers_ground_truth": dict(q.answers)}
        try:
            result = run_agent(graph, q.question, embed, cfg, at_s=at_s,
                               expected_type=q.type if answer_type_given else None, client=client,
                               temporal_filtering=temporal_filtering)
        except EndpointError as exc:
            failures += 1
            log.warning("question '%s': %s", q.id, exc)
            answers[q.id] = None
            record.update(status="failed", error=str(exc))
            traces.append(record)
            if failures >= MAX_CONSECUTIVE_FAILURES:
                _write(out_dir, answers, traces, None, producer, scene_graph, questions_path)
                raise EndpointError(f"{failures} questions in a row failed; stopping (partial results in "
                                    f"'{out_dir}'). Last error: {exc}") from None
            continue
        failures = 0
        for key, value in result.usage.items():
            usage[key] = usage.get(key, 0) + value
        answers[q.id] = {"answer": None, "type": q.type, "reasoning": ""} if result.answer is None \
            else result.answer.to_dict()
        record.update(result.to_dict())
        record["id"], record["type"] = q.id, q.type
        record["text_match"] = _text_match(q, result.answer.answer if result.answer else None)
        traces.append(record)
        _write(out_dir, answers, traces, None, producer, scene_graph, questions_path)

    pset = navqa.PredictionSet(
        seed="0", files=(str(pred_path),),
        answers={qid: (navqa.Answer(failed=True) if a is None else navqa.Answer(value=a.get("answer"),
                                                                                 declared_type=a.get("type")))
                 for qid, a in answers.items()},
        where={qid: f"{pred_path}: entry '{qid}'" for qid in answers})
    samples = navqa.score_all(scored_questions, [pset], settings)
    doc = navqa.metrics_document(samples, settings, questions=[str(questions_path)], predictions=[pset],
                                 producer=producer)
    by_id = {s.question_id: s for s in samples}
    for record in traces:
        s = by_id.get(record["id"])
        if s is not None:
            record["score"] = {"status": s.status, **s.metrics}
    text_matches = [r["text_match"] for r in traces if r.get("text_match") is not None]
    doc.update({
        "run": {"format": RUN_FORMAT, "schema_version": RUN_SCHEMA_VERSION, "scene_graph": scene_graph,
                "model": client.settings.model, "base_url": client.settings.base_url,
                "num_questions": len(questions), "num_failed": sum(1 for a in answers.values() if a is None),
                "usage": usage, "elapsed_s": round(time.monotonic() - started, 3),
                "outputs": {"predictions": str(pred_path), "traces": str(trace_path), "metrics": str(metrics_path)}},
        "extra": {"text_match_accuracy": (sum(text_matches) / len(text_matches)) if text_matches else None,
                  "num_text_match": len(text_matches),
                  "note": "outside the daaam protocol (DAAAM leaves text answers unjudged): counting answers "
                          "compared as numbers, others as whole-word matches of the ground-truth text"},
    })
    _write(out_dir, answers, traces, doc, producer, scene_graph, questions_path)
    return doc


def _write(out_dir: Path, answers: dict[str, Any], traces: list[dict[str, Any]], metrics: dict[str, Any] | None,
           producer: str, scene_graph: str, questions_path: Path) -> None:
    meta = {"seed_id": "0", "producer": producer, "scene_graph": scene_graph, "questions": str(questions_path),
            "units": "time: seconds from start, duration: seconds (daaam protocol)"}
    # DAAAM's result layout: a failed agent call is "response": null, no answer is {"answer": null}.
    responses = [{"id": qid, "type": None if a is None else a.get("type"),
                  "response": None if a is None else {"answer": a.get("answer"), "reasoning": a.get("reasoning", "")}}
                 for qid, a in answers.items()]
    write_json_atomic(out_dir / "predictions.json", {"metadata": meta, "responses": responses})
    write_json_atomic(out_dir / "traces.json", {"format": RUN_FORMAT, "schema_version": RUN_SCHEMA_VERSION,
                                                **meta, "questions": traces})
    if metrics is not None:
        write_json_atomic(out_dir / "metrics.json", metrics)
