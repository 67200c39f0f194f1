"""NaVQA / OC-NaVQA scoring of agent answers, reproducing ReMEmbR's and DAAAM's evaluation.

Two protocols, each as its public code computes it (``../shared/REFERENCE.md``):

``remembr`` (2.5, ReMEmbR ``remembr/scripts/eval.py``)
    Answers in the units of ReMEmbR's agent: time = minutes ago, duration = minutes, position =
    ``[x, y, z]`` metres, binary = ``yes``/``no``. A binary answer other than yes/no leaves no
    ``binary_iscorrect`` key (the question still counts in ``num_binary``, and in the accuracy as
    wrong, as ReMEmbR's running print counts it). A missing answer drops the metric key.
    Text questions are skipped.

``daaam`` (2.7, DAAAM ``scripts/eval_navqa.py``)
    Answers in the units of DAAAM's agent: time = seconds from the sequence start, converted with
    the ``current time`` of the question prefix to ``(current_s - answer_s) / 60`` minutes ago;
    duration = seconds, divided by 60. A missing answer becomes ``[0, 0, 0]``, ``0 s`` or
    ``"unknown"``; a position of another shape than the ground truth scores ``inf`` and is left
    out of the mean. Text answers are stored, not judged (``JUDGE_TEXT_ANSWERS = False``).

Both pool every (question, seed) sample of a bucket into one mean ("sample-level averaging"),
per ``ALL`` and per length bucket taken from the question id (``LONG``/``MEDIUM``/``SHORT``,
substring of the id as DAAAM's ``category_of``; an id with none falls back to the item's
``length_category``, e.g. ``FULL_SEQUENCE``).

File reading lives here too (questions JSON, OC-NaVQA / NaVQA CSV, predictions JSON); nothing
here imports the CLI.
"""

from __future__ import annotations

import csv
import difflib
import json
import logging
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from daaam_cli.errors import InputError

log = logging.getLogger(__name__)

PROTOCOLS: tuple[str, ...] = ("remembr", "daaam")
QUESTION_TYPES: tuple[str, ...] = ("binary", "position", "time", "duration", "text")
LENGTH_BUCKETS: tuple[str, ...] = ("LONG", "MEDIUM", "SHORT")
BUCKETS: tuple[str, ...] = ("ALL", *LENGTH_BUCKETS)
METRIC_FORMAT = "daaam.eval.navqa"
METRIC_SCHEMA_VERSION = 1

# DAAAM's QUESTION_PREFIX (scripts/eval_navqa.py): the current time in seconds from the sequence start.
CURRENT_TIME_PREFIX = re.compile(r"current time is ([\d.]+) seconds from start")
# ReMEmbR AgentOutput fields read per annotated question type (remembr/agents/agent.py).
AGENT_OUTPUT_FIELDS: Mapping[str, str] = {t: t for t in QUESTION_TYPES}
# DAAAM's RESPONSE_TYPES maps time and duration to one TimeResponse: the two are interchangeable.
_RESPONSE_CLASS: Mapping[str, str] = {"binary": "binary", "position": "position", "time": "time",
                                      "duration": "time", "text": "text", "number": "time"}
# Answer states of one (question, seed) sample.
SCORED, MISSING, WRONG_TYPE, INVALID, FAILED, NO_GROUND_TRUTH, UNJUDGED = (
    "scored", "missing", "wrong_type", "invalid", "failed", "no_ground_truth", "unjudged")
_ABSENT = object()


# -- data model --------------------------------------------------------------------------------

@dataclass(frozen=True)
class Question:
    """One NaVQA / OC-NaVQA item: annotated ``type``, ground-truth ``answers``, where it came from."""

    id: str
    type: str
    question: str
    answers: Mapping[str, Any]
    length_category: str | None
    source: str

    @property
    def bucket(self) -> str:
        """``LONG``/``MEDIUM``/``SHORT`` as a substring of the id (DAAAM ``category_of``), else
        the item's ``length_category`` (``FULL_SEQUENCE``), else ``UNKNOWN``."""
        for name in LENGTH_BUCKETS:
            if name in self.id:
                return name
        return self.length_category or "UNKNOWN"

    @property
    def where(self) -> str:
        return f"{self.source}: entry '{self.id}'"


@dataclass(frozen=True)
class Annotation:
    """One row of the NaVQA ``data.csv`` / OC-NaVQA ``oc-navqa_data.csv``."""

    id: str
    question: str
    type: str
    text_answer: str
    parsable_answer: str
    gt_position_xyz: tuple[float, float, float] | None


@dataclass(frozen=True)
class Answer:
    """What an agent returned for one question.

    ``value`` with an optional ``declared_type`` for plain values and ``{"answer": ..., "type": ...}``
    objects; ``agent_output`` for ReMEmbR ``AgentOutput``-style dicts (one field per type);
    ``failed`` for a DAAAM result entry whose agent call raised (``"response": null``).
    """

    value: Any = None
    declared_type: str | None = None
    agent_output: Mapping[str, Any] | None = None
    failed: bool = False


@dataclass(frozen=True)
class PredictionSet:
    """The answers of one seed (one or more prediction files)."""

    seed: str
    files: tuple[str, ...]
    answers: Mapping[str, Answer]
    where: Mapping[str, str]  # question id → "file: entry 'id'" for messages


@dataclass(frozen=True)
class ScoringSettings:
    """The protocol and the choices that come with it, recorded in the metrics.

    ``answer_type_given``: the agent was told the annotated answer type (DAAAM's
    ``RESPONSE_TYPES``). For scoring it means the expected type is the annotation's: an answer is
    read as that type, and an answer object declaring another type is an input error. Without it
    (ReMEmbR's agent picks its own type) an answer whose declared or evident type differs is a
    ``wrong_type`` answer, scored like a missing one under the protocol's rule.
    ``temporal_filtering``: the agent's memory held only what was observed up to the question's
    time (DAAAM ``ENABLE_TEMPORAL_FILTERING``; ReMEmbR's per-question caption window). Scoring
    does not filter anything; the flag is recorded so that results made with and without it are
    not compared, and is what ``daaam eval run`` applies.
    """

    protocol: str
    answer_type_given: bool
    temporal_filtering: bool = True

    def __post_init__(self) -> None:
        if self.protocol not in PROTOCOLS:
            raise InputError(f"unknown protocol '{self.protocol}'; expected one of {', '.join(PROTOCOLS)}")

    @classmethod
    def for_protocol(cls, protocol: str, answer_type_given: bool | None = None,
                     temporal_filtering: bool | None = None) -> ScoringSettings:
        """Protocol defaults: daaam tells the agent the type, remembr does not; both filter in time."""
        return cls(protocol=protocol,
                   answer_type_given=(protocol == "daaam") if answer_type_given is None else answer_type_given,
                   temporal_filtering=True if temporal_filtering is None else temporal_filtering)


@dataclass
class SampleScore:
    """The score of one (question, seed) pair; ``metrics`` uses the peers' keys
    (``binary_iscorrect``, ``position_error`` m, ``time_error`` / ``duration_error`` min)."""

    question_id: str
    seed: str
    type: str
    bucket: str
    status: str
    metrics: dict[str, float] = field(default_factory=dict)


# -- reading files -----------------------------------------------------------------------------

def _read_json(path: Path, what: str) -> Any:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{what} file '{path}' does not exist")
    except OSError as exc:
        raise InputError(f"cannot read {what} file '{path}': {exc.strerror or exc}")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{what} file '{path}' is not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}")


def question_files(path: Path) -> list[Path]:
    """``path`` itself, or every ``*.json`` below a folder (sorted)."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.rglob("*.json") if p.is_file())
        if not files:
            raise InputError(f"question folder '{path}' holds no .json files; expected per-sequence files such as "
                             "'0/human_qa_fullseq_v2_seconds.json'")
        return files
    if not path.exists():
        raise InputError(f"question file '{path}' does not exist")
    return [path]


def load_questions(paths: Iterable[Path], annotations: Mapping[str, Annotation] | None = None,
                   annotations_source: str = "") -> list[Question]:
    """Read question files in the ReMEmbR / OC-NaVQA layout ``{"version", "data": [...]}``.

    Filled items (``type`` and ``answers`` present) are taken as they are; with ``annotations``
    their question text after the prefix and, for positions with a ``GT Response``, the ground
    truth are replaced (DAAAM ``apply_corrected_annotation``). Skeleton items (NaVQA
    ``qa_unfilled.json``: no ``type``/``answers``) need ``annotations`` to be filled.
    """
    questions: list[Question] = []
    seen: dict[str, str] = {}
    for path in paths:
        for file in question_files(Path(path)):
            for q in _questions_of_file(file, annotations, annotations_source):
                if q.id in seen:
                    raise InputError(f"{file}: entry '{q.id}' is also in '{seen[q.id]}'; each question id may "
                                     "appear once in the question set")
                seen[q.id] = str(file)
                questions.append(q)
    return questions


def _questions_of_file(path: Path, annotations: Mapping[str, Annotation] | None,
                       annotations_source: str) -> list[Question]:
    doc = _read_json(path, "question")
    if not isinstance(doc, dict) or not isinstance(doc.get("data"), list):
        found = f"an object with keys {sorted(doc)}" if isinstance(doc, dict) else f"a {type(doc).__name__}"
        raise InputError(f"question file '{path}' is not in the NaVQA layout: expected {{\"version\": ..., "
                         f"\"data\": [...]}}, found {found}")
    out: list[Question] = []
    for index, item in enumerate(doc["data"]):
        if not isinstance(item, dict) or not isinstance(item.get("id"), str) or not item["id"]:
            raise InputError(f"{path}: data[{index}] has no string 'id'; every question needs one")
        qid = item["id"]
        where = f"{path}: entry '{qid}'"
        skeleton = "type" not in item and "answers" not in item
        if skeleton:
            if annotations is None:
                raise InputError(f"{where} has no 'type' or 'answers' (a NaVQA qa_unfilled.json skeleton); pass "
                                 "the answers with --annotations data.csv")
            if qid not in annotations:
                raise InputError(f"{where} is not in the annotations '{annotations_source}'")
            out.append(_fill_from_annotation(item, annotations[qid], str(path)))
            continue
        for key in ("type", "answers"):
            if key not in item:
                raise InputError(f"{where} has no '{key}'; a filled question needs 'type' and 'answers'")
        q_type = item["type"]
        if q_type not in QUESTION_TYPES:
            raise InputError(f"{where} has type {q_type!r}; expected one of {', '.join(QUESTION_TYPES)}")
        if not isinstance(item["answers"], dict):
            raise InputError(f"{where}: 'answers' must be an object, found {type(item['answers']).__name__}")
        text = item.get("question", "")
        if not isinstance(text, str):
            raise InputError(f"{where}: 'question' must be a string")
        q = Question(id=qid, type=q_type, question=text, answers=dict(item["answers"]),
                     length_category=item.get("length_category"), source=str(path))
        if annotations is not None:
            if qid not in annotations:
                raise InputError(f"{where} is not in the annotations '{annotations_source}' (DAAAM requires every "
                                 "question to have a corrected annotation)")
            q = apply_corrected_annotation(q, annotations[qid])
        out.append(q)
    return out


def apply_corrected_annotation(q: Question, ann: Annotation) -> Question:
    """Replace the question text after the time/position prefix, and a position's ground truth
    when the CSV has a ``GT Response`` (DAAAM ``apply_corrected_annotation``)."""
    prefix, sep, _ = q.question.rpartition("\n")
    text = f"{prefix}\n {ann.question}" if sep else ann.question
    answers = q.answers
    if q.type == "position" and ann.gt_position_xyz is not None:
        answers = {"position": list(ann.gt_position_xyz)}
    return replace(q, question=text, answers=answers)


def _fill_from_annotation(item: Mapping[str, Any], ann: Annotation, source: str) -> Question:
    """Fill a skeleton the way ReMEmbR's ``form_question_jsons.py`` does where the CSV suffices.

    A position without ``GT Response`` (ReMEmbR uses the robot pose from CODa) and a time (ReMEmbR
    uses the caption time from CODa) have no ground truth here: they count as ``no_ground_truth``.
    """
    answers: dict[str, Any]
    if ann.type == "binary":
        answers = {"text": [ann.parsable_answer, ann.parsable_answer]}
    elif ann.type == "text":
        answers = {"text": [ann.text_answer]}
    elif ann.type == "duration":
        try:
            answers = {"text": [f"{ann.parsable_answer.strip()} minutes"], "duration": float(ann.parsable_answer)}
        except ValueError:
            answers = {"text": [ann.text_answer], "duration": ann.parsable_answer}
    elif ann.type == "position":
        answers = {"position": list(ann.gt_position_xyz) if ann.gt_position_xyz is not None else None}
    else:
        answers = {"text": [ann.text_answer], "time": None}
    return Question(id=ann.id, type=ann.type, question=ann.question, answers=answers,
                    length_category=item.get("length_category"), source=source)


_CSV_COLUMNS = {"uuid": "UUID", "question": "Question", "type": "Type (binary, position, time, text)",
                "text_answer": "Text answer", "parsable_answer": "Parsable answer", "gt_response": "GT Response"}


def load_annotations(path: Path) -> dict[str, Annotation]:
    """Read the NaVQA ``data.csv`` or an OC-NaVQA ``oc-navqa_data*.csv`` (header cells may hold
    line breaks; ``GT Response`` = ``[x y z]`` metres in CODa ``dense_global``, OC-NaVQA only)."""
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise InputError(f"annotation file '{path}' does not exist")
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read annotation CSV '{path}': {exc}")
    if not rows:
        raise InputError(f"annotation CSV '{path}' is empty")
    header = [" ".join(cell.split()) for cell in rows[0]]
    index: dict[str, int] = {}
    for key, name in _CSV_COLUMNS.items():
        if name in header:
            index[key] = header.index(name)
        elif key != "gt_response":
            raise InputError(f"annotation CSV '{path}' has no column '{name}'; expected the NaVQA data.csv / "
                             f"OC-NaVQA header, found {', '.join(repr(h) for h in header)}")
    out: dict[str, Annotation] = {}
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue

        def cell(key: str, row: list[str] = row) -> str:
            i = index.get(key)
            return row[i] if i is not None and i < len(row) else ""

        uuid = cell("uuid").strip()
        if not uuid:
            raise InputError(f"annotation CSV '{path}' row {line} has no UUID")
        gt_text = cell("gt_response").strip()
        gt: tuple[float, float, float] | None = None
        if gt_text.startswith("["):
            values = gt_text.strip("[]").replace(",", " ").split()
            try:
                numbers = [float(v) for v in values]
            except ValueError:
                numbers = []
            if len(numbers) != 3:
                raise InputError(f"annotation CSV '{path}': entry '{uuid}' has GT Response {gt_text!r}; expected "
                                 "three numbers such as '[-79.63 78.75 -0.55]'")
            gt = (numbers[0], numbers[1], numbers[2])
        out[uuid] = Annotation(id=uuid, question=cell("question"), type=cell("type").strip(),
                               text_answer=cell("text_answer"), parsable_answer=cell("parsable_answer").strip(),
                               gt_position_xyz=gt)
    return out


def parse_answer(raw: Any, where: str) -> Answer:
    """One prediction entry: a bare value, ``{"answer": v, "type"?: t}`` or an ``AgentOutput`` dict."""
    if isinstance(raw, dict):
        if "answer" in raw:
            declared = raw.get("type")
            if declared is not None and declared not in QUESTION_TYPES:
                raise InputError(f"{where} declares type {declared!r}; expected one of {', '.join(QUESTION_TYPES)}")
            return Answer(value=raw["answer"], declared_type=declared)
        if any(k in raw for k in AGENT_OUTPUT_FIELDS.values()):
            return Answer(agent_output=raw)
        raise InputError(f"{where}: answer object has keys {sorted(raw)}; expected {{\"answer\": ...}} or a ReMEmbR "
                         "AgentOutput with binary/position/time/duration/text")
    return Answer(value=raw)


def load_predictions(paths: Sequence[Path], question_ids: Iterable[str] = ()) -> list[PredictionSet]:
    """Read prediction files; files naming the same seed are merged into one set.

    Accepted layouts: ``{question_id: answer}`` (one seed per file); ``{"seed": s, "answers":
    {question_id: answer}}``; and the peers' result files ``{"responses": [...]}`` (DAAAM
    ``navqa_eval_seq_<seq>_<seed>_*.json``, seed from ``metadata.seed_id``; ReMEmbR
    ``out/<seq>/<qa>/<model>.json``, one seed per file). ``question_ids``, when given, are checked:
    an answer to an unknown question is an input error.
    """
    known = set(question_ids)
    sets: dict[str, dict[str, Any]] = {}
    for path in paths:
        path = Path(path)
        doc = _read_json(path, "predictions")
        seed, entries = _prediction_entries(doc, path)
        target = sets.setdefault(seed, {"files": [], "answers": {}, "where": {}})
        target["files"].append(str(path))
        for qid, raw, where in entries:
            if known and qid not in known:
                close = difflib.get_close_matches(qid, known, n=1)
                hint = f"; did you mean '{close[0]}'?" if close else "; pass the question files these answers belong to"
                raise InputError(f"{where} is not a question of the given question files ({len(known)} questions)"
                                 f"{hint}")
            if qid in target["answers"]:
                raise InputError(f"{where} is answered twice for seed '{seed}' (also in {target['where'][qid]})")
            target["answers"][qid] = raw if isinstance(raw, Answer) else parse_answer(raw, where)
            target["where"][qid] = where
    return [PredictionSet(seed=seed, files=tuple(v["files"]), answers=v["answers"], where=v["where"])
            for seed, v in sets.items()]


def _prediction_entries(doc: Any, path: Path) -> tuple[str, list[tuple[str, Any, str]]]:
    if not isinstance(doc, dict):
        raise InputError(f"predictions file '{path}' must hold a JSON object {{question_id: answer}}, found a "
                         f"{type(doc).__name__}")
    if isinstance(doc.get("responses"), list):
        metadata = doc.get("metadata") if isinstance(doc.get("metadata"), dict) else {}
        seed = str(metadata["seed_id"]) if "seed_id" in metadata else str(path)
        entries: list[tuple[str, Any, str]] = []
        for index, item in enumerate(doc["responses"]):
            if item == {}:  # ReMEmbR's placeholder for a skipped text question
                continue
            if not isinstance(item, dict) or not isinstance(item.get("id"), str):
                raise InputError(f"{path}: responses[{index}] has no string 'id'")
            where = f"{path}: entry '{item['id']}'"
            if "response" not in item:
                raise InputError(f"{where} has no 'response'; expected a DAAAM or ReMEmbR result entry")
            response = item["response"]
            if response is None:
                entries.append((item["id"], Answer(failed=True), where))
            elif isinstance(response, dict) and "answer" in response:
                entries.append((item["id"], {"answer": response["answer"], "type": item.get("type")}, where))
            else:
                entries.append((item["id"], response, where))
        return seed, entries
    if "answers" in doc and isinstance(doc["answers"], dict) and set(doc) <= {"seed", "answers", "version", "metadata"}:
        seed = str(doc["seed"]) if "seed" in doc else str(path)
        return seed, [(qid, raw, f"{path}: entry '{qid}'") for qid, raw in doc["answers"].items()]
    return str(path), [(qid, raw, f"{path}: entry '{qid}'") for qid, raw in doc.items()]


# -- scoring -----------------------------------------------------------------------------------

def current_time_s(q: Question) -> float:
    """Seconds from the sequence start, parsed from the question prefix (DAAAM ``QUESTION_PREFIX``)."""
    match = CURRENT_TIME_PREFIX.search(q.question)
    if match is None:
        raise InputError(f"{q.where} has no 'The current time is … seconds from start' prefix; the daaam protocol "
                         "needs it to turn an answer in seconds from start into minutes ago")
    try:
        return float(match.group(1))
    except ValueError:
        raise InputError(f"{q.where}: cannot read the current time {match.group(1)!r} in its prefix")


def _evident_type(value: Any) -> str:
    """The type an undeclared answer value shows: binary, position, number (time/duration), text."""
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, (list, tuple)):
        return "position"
    if isinstance(value, str):
        text = value.strip()
        if text.lower() in ("yes", "no"):
            return "binary"
        try:
            float(text)
            return "number"
        except ValueError:
            pass
        if text.startswith("[") and text.endswith("]"):
            return "position"
        return "text"
    return type(value).__name__


def _resolve(q: Question, answer: Answer | None, settings: ScoringSettings, where: str) -> tuple[Any, str]:
    """The answer value for the annotated type and its state (scored / missing / wrong_type / failed)."""
    if answer is None:
        return None, MISSING
    if answer.failed:
        return None, FAILED
    if answer.agent_output is not None:
        # ReMEmbR's scorer reads the field of the annotated type and ignores the declared type.
        value = answer.agent_output.get(AGENT_OUTPUT_FIELDS[q.type])
        return value, (MISSING if value is None else SCORED)
    if answer.value is None:
        return None, MISSING
    if settings.answer_type_given:
        if answer.declared_type is not None and _RESPONSE_CLASS[answer.declared_type] != _RESPONSE_CLASS[q.type]:
            raise InputError(f"{where} declares type '{answer.declared_type}' but the question is '{q.type}'; with "
                             "the answer type given the agent answers the annotated type")
        return answer.value, SCORED
    shown = answer.declared_type or _evident_type(answer.value)
    if _RESPONSE_CLASS.get(shown) != _RESPONSE_CLASS[q.type]:
        return None, WRONG_TYPE
    return answer.value, SCORED


def _number(value: Any, where: str, what: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{where}: {what} must be a number, found {value!r}")
    try:
        result = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {what} must be a number, found {value!r}")
    if not math.isfinite(result):
        raise InputError(f"{where}: {what} must be finite, found {value!r}")
    return result


def _vector(value: Any, where: str, what: str) -> list[float]:
    if not isinstance(value, (list, tuple)):
        raise InputError(f"{where}: {what} must be a list [x, y, z] of numbers, found {value!r}")
    return [_number(v, where, what) for v in value]


def _gt_vector(q: Question) -> list[float] | None:
    gt = q.answers.get("position", _ABSENT)
    if gt is _ABSENT:
        raise InputError(f"{q.where} is a position question without answers.position")
    if gt is None or isinstance(gt, str):  # ReMEmbR's unparsable fallback, or a skeleton without GT Response
        return None
    vec = _vector(gt, q.where, "answers.position")
    if len(vec) != 3:
        raise InputError(f"{q.where}: answers.position has {len(vec)} values; expected [x, y, z]")
    return vec


def _gt_minutes(q: Question) -> float | None:
    gt = q.answers.get(q.type, _ABSENT)
    if gt is _ABSENT:
        raise InputError(f"{q.where} is a {q.type} question without answers.{q.type}")
    if gt is None or (isinstance(gt, str) and _evident_type(gt) != "number"):
        return None
    return _number(gt, q.where, f"answers.{q.type}")


def score_sample(q: Question, answer: Answer | None, settings: ScoringSettings, seed: str = "0",
                 where: str | None = None) -> SampleScore:
    """Score one answer (``None`` = not answered) to one question under ``settings.protocol``."""
    where = where or f"predictions for seed '{seed}': entry '{q.id}'"
    sample = SampleScore(question_id=q.id, seed=seed, type=q.type, bucket=q.bucket, status=SCORED)
    if q.type == "text":
        sample.status = UNJUDGED
        return sample
    if q.type == "position":
        gt_vec = _gt_vector(q)
        if gt_vec is None:
            sample.status = NO_GROUND_TRUTH
            return sample
    elif q.type in ("time", "duration"):
        gt_min = _gt_minutes(q)
        if gt_min is None:
            sample.status = NO_GROUND_TRUTH
            return sample
    value, state = _resolve(q, answer, settings, where)
    sample.status = state
    if state == FAILED:
        return sample
    if settings.protocol == "remembr":
        _score_remembr(q, value, state, sample, where)
    else:
        _score_daaam(q, value, sample, where)
    return sample


def _score_remembr(q: Question, value: Any, state: str, sample: SampleScore, where: str) -> None:
    if state != SCORED:
        return  # ReMEmbR leaves no metric key; binary still counts in num_binary
    if q.type == "binary":
        gt_texts = q.answers.get("text")
        if not isinstance(gt_texts, list) or len(gt_texts) < 2 or not isinstance(gt_texts[1], str):
            raise InputError(f"{q.where}: answers.text must hold two strings; ReMEmbR scores against the second")
        if not isinstance(value, str):
            raise InputError(f"{where}: binary answer must be the string 'yes' or 'no', found {value!r}")
        if value.lower() in ("yes", "no"):
            sample.metrics["binary_iscorrect"] = float(value.lower() == gt_texts[1].lower())
        else:
            sample.status = INVALID
    elif q.type == "position":
        if isinstance(value, str):
            value = _parse_position_text(value, where)
        pred = _vector(value, where, "position answer")
        if len(pred) != 3:
            raise InputError(f"{where}: position answer has {len(pred)} values {value!r}; the remembr protocol needs "
                             "[x, y, z] (ReMEmbR's agent retries until it has three)")
        sample.metrics["position_error"] = math.dist(_gt_vector(q) or [], pred)
    else:  # time (minutes ago) or duration (minutes)
        pred_min = _number(value, where, f"{q.type} answer (minutes{' ago' if q.type == 'time' else ''})")
        sample.metrics[f"{q.type}_error"] = abs((_gt_minutes(q) or 0.0) - pred_min)


def _parse_position_text(text: str, where: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        raise InputError(f"{where}: position answer {text!r} is not a list [x, y, z]")


def _score_daaam(q: Question, value: Any, sample: SampleScore, where: str) -> None:
    if q.type == "position":
        gt_vec = _gt_vector(q) or []
        pred = _vector(value, where, "position answer") if value is not None else [0.0, 0.0, 0.0]
        if len(pred) == len(gt_vec):
            sample.metrics["position_error"] = math.dist(gt_vec, pred)
        else:  # DAAAM scores inf and leaves it out of the mean
            sample.metrics["position_error"] = math.inf
            sample.status = INVALID
    elif q.type == "binary":
        texts = q.answers.get("text")
        gt = next((t.lower().strip() for t in texts if isinstance(t, str) and t.lower().strip() in ("yes", "no")),
                  None) if isinstance(texts, list) else None
        if gt is None:
            raise InputError(f"{q.where}: answers.text holds no 'yes'/'no'; DAAAM scores against the first one")
        if value is not None and not isinstance(value, str):
            raise InputError(f"{where}: binary answer must be a string such as 'yes' or 'no', found {value!r}")
        pred = value.lower().strip() if value is not None else "unknown"
        sample.metrics["binary_iscorrect"] = float(pred == gt)
    else:
        gt_min = _gt_minutes(q) or 0.0
        pred_s = _number(value, where, f"{q.type} answer (seconds{' from start' if q.type == 'time' else ''})") \
            if value is not None else 0.0
        pred_min = (current_time_s(q) - pred_s) / 60.0 if q.type == "time" else pred_s / 60.0
        sample.metrics[f"{q.type}_error"] = abs(gt_min - pred_min)


def score_all(questions: Sequence[Question], predictions: Sequence[PredictionSet],
              settings: ScoringSettings) -> list[SampleScore]:
    """Every (question, seed) sample; a question a seed does not answer is a missing answer."""
    samples: list[SampleScore] = []
    for pset in predictions:
        for q in questions:
            answer = pset.answers.get(q.id)
            samples.append(score_sample(q, answer, settings, seed=pset.seed,
                                        where=pset.where.get(q.id)))
    return samples


def _mean(values: list[float]) -> float | None:
    return math.fsum(values) / len(values) if values else None


def aggregate(samples: Sequence[SampleScore]) -> dict[str, dict[str, Any]]:
    """Sample-level means over all (question, seed) samples, for ``ALL`` and each length bucket.

    ``binary_accuracy`` / ``question_accuracy`` (no text judge: binary only) average over every
    binary sample that was not a failed agent call — a missing or non-yes/no answer counts as
    wrong (DAAAM scores it 'unknown'; ReMEmbR's running print divides by ``num_binary``).
    ``spatial_error`` (m) averages finite position errors; ``temporal_error`` (min) pools time and
    duration errors. ``num_<metric>`` is the number of samples averaged.
    """
    names = list(BUCKETS) + sorted({s.bucket for s in samples} - set(BUCKETS))
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        chosen = [s for s in samples if name == "ALL" or s.bucket == name]
        if name not in BUCKETS and not chosen:
            continue
        binary = [s.metrics.get("binary_iscorrect", 0.0) for s in chosen
                  if s.type == "binary" and s.status != FAILED]
        spatial = [s.metrics["position_error"] for s in chosen
                   if "position_error" in s.metrics and math.isfinite(s.metrics["position_error"])]
        time_e = [s.metrics["time_error"] for s in chosen if "time_error" in s.metrics]
        duration_e = [s.metrics["duration_error"] for s in chosen if "duration_error" in s.metrics]
        row: dict[str, Any] = {
            "question_accuracy": _mean(binary),
            "binary_accuracy": _mean(binary),
            "spatial_error": _mean(spatial),
            "temporal_error": _mean(time_e + duration_e),
            "time_error": _mean(time_e),
            "duration_error": _mean(duration_e),
            "num_question_accuracy": len(binary),
            "num_binary_accuracy": len(binary),
            "num_spatial_error": len(spatial),
            "num_temporal_error": len(time_e) + len(duration_e),
            "num_time_error": len(time_e),
            "num_duration_error": len(duration_e),
            "num_questions": len(chosen),
        }
        for q_type in QUESTION_TYPES:
            row[f"num_{q_type}"] = sum(1 for s in chosen if s.type == q_type)
        for status in (MISSING, WRONG_TYPE, INVALID, FAILED, NO_GROUND_TRUTH):
            row[f"num_{status}"] = sum(1 for s in chosen if s.status == status)
        row["num_text_unjudged"] = sum(1 for s in chosen if s.status == UNJUDGED)
        out[name] = row
    return out


def metrics_document(samples: Sequence[SampleScore], settings: ScoringSettings, *,
                     questions: Sequence[str] = (), annotations: str | None = None,
                     predictions: Sequence[PredictionSet] = (), producer: str = "") -> dict[str, Any]:
    """The self-describing metrics JSON: format, settings, inputs, and per-bucket metrics."""
    return {
        "format": METRIC_FORMAT,
        "schema_version": METRIC_SCHEMA_VERSION,
        "producer": producer,
        "protocol": settings.protocol,
        "answer_type_given": settings.answer_type_given,
        "temporal_filtering": settings.temporal_filtering,
        "judge_text_answers": False,
        "aggregation": "sample_level_averaging_all_seeds",
        "units": {"spatial_error": "m", "temporal_error": "min", "time_error": "min (ago)", "duration_error": "min",
                  "answers": ("time: minutes ago, duration: minutes" if settings.protocol == "remembr"
                              else "time: seconds from start, duration: seconds")},
        "inputs": {"questions": list(questions), "annotations": annotations,
                   "predictions": [{"seed": p.seed, "files": list(p.files)} for p in predictions]},
        "num_seeds": len(predictions),
        "metrics": aggregate(samples),
    }


def evaluate_navqa(question_paths: Sequence[Path], prediction_paths: Sequence[Path], settings: ScoringSettings,
                   annotations_path: Path | None = None, producer: str = "") -> dict[str, Any]:
    """Read the files, score every (question, seed) sample and return the metrics document."""
    annotations = load_annotations(annotations_path) if annotations_path is not None else None
    questions = load_questions(question_paths, annotations, str(annotations_path or ""))
    if not questions:
        raise InputError(f"no questions in {', '.join(str(p) for p in question_paths)}")
    if not prediction_paths:
        raise InputError("no predictions file given; pass --predictions FILE (once per seed)")
    predictions = load_predictions(prediction_paths, [q.id for q in questions])
    _warn_uncovered(questions, predictions)
    samples = score_all(questions, predictions, settings)
    return metrics_document(samples, settings, questions=[str(p) for p in question_paths],
                            annotations=str(annotations_path) if annotations_path is not None else None,
                            predictions=predictions, producer=producer)


def _warn_uncovered(questions: Sequence[Question], predictions: Sequence[PredictionSet]) -> None:
    by_source: dict[str, list[str]] = {}
    for q in questions:
        by_source.setdefault(q.source, []).append(q.id)
    for pset in predictions:
        unanswered = [src for src, ids in by_source.items() if not any(i in pset.answers for i in ids)]
        if unanswered:
            count = sum(len(by_source[src]) for src in unanswered)
            log.warning("seed '%s' answers none of the %d questions of %d question file(s) (%s); they count as "
                        "missing answers (pass only the question files you answered)", pset.seed, count,
                        len(unanswered), ", ".join(unanswered))
