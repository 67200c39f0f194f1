"""The retrieval-augmented tool-calling agent (paper §3F, appendix B).

Any OpenAI-compatible chat-completions server works (OpenAI, vLLM, llama.cpp, Ollama …):
the agent sends the question with the JSON-schema ``function`` tools of
:mod:`daaam_cli.query.tools` plus a final ``answer`` tool, executes the model's tool calls
against the scene graph (cut to what had been observed at the question's time), sends the
results back, and stops when the model calls ``answer``. The answer is typed as DAAAM's
agent types it (``../shared/REFERENCE.md`` 2.7): binary ``"yes"``/``"no"``, position
``[x, y, z]`` metres, time = **seconds from the start of the recording**, duration =
seconds, text. The HTTP client is the standard library's; nothing here imports the CLI.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from http.client import HTTPException
from typing import Any

from daaam_cli.artifacts.atomic import json_default
from daaam_cli.core.scene_graph import SceneGraph
from daaam_cli.errors import DaaamError, EndpointError, InputError
from daaam_cli.query import tools
from daaam_cli.query.config import QueryConfig

log = logging.getLogger(__name__)

ANSWER_TYPES: tuple[str, ...] = ("binary", "position", "time", "duration", "text")
RESULT_FORMAT = "daaam.query"
RESULT_SCHEMA_VERSION = 1
DEFAULT_MODEL = "gpt-5-mini"
ENV_BASE_URL = "DAAAM_LLM_BASE_URL"
ENV_MODEL = "DAAAM_LLM_MODEL"
# DAAAM's QUESTION_PREFIX: "The current time is {t:.2f} seconds from start and you are located at [x, y, z]."
CURRENT_TIME_PREFIX = re.compile(r"current time is\s+([-+]?\d+(?:\.\d*)?)\s+seconds from start", re.IGNORECASE)

_SYSTEM_PROMPT = """\
You answer questions for a mobile robot from its spatio-temporal memory: a 4D scene graph \
built from what the robot saw while it moved. You reach the memory only through the tools.
- Objects carry a detailed description, a 3D position [x, y, z] in metres in the world frame \
(z is up), an observation_timeline of [start, end] intervals when the robot saw them, a \
description history, and placements when they were moved.
- Regions are areas of the environment (rooms, corridors, …) with a summary and the times and \
positions at which the robot entered and left them.
- The robot's own trajectory gives its position and heading (degrees about z) over time.
All times are seconds from the start of the recording. The memory holds only what had been \
observed up to the current time given in the question.
Gather evidence with the tools (several calls are fine), then call the `answer` tool exactly \
once. Answer formats:
- binary: "yes" or "no"
- position: [x, y, z] in metres in the world frame
- time: a moment, in seconds from the start of the recording (not "ago")
- duration: a length of time, in seconds
- text: a short sentence
Always give your best guess instead of refusing."""

_TYPE_HINT = {
    "binary": '"yes" or "no"',
    "position": "[x, y, z] in metres in the world frame",
    "time": "a moment in seconds from the start of the recording",
    "duration": "a length of time in seconds",
    "text": "a short sentence",
}


# -- endpoint and HTTP client ------------------------------------------------------------------

@dataclass(frozen=True)
class EndpointSettings:
    """Where and how to send chat requests (resolved from :class:`QueryConfig` and the environment)."""

    base_url: str
    model: str
    api_key: str | None = None
    timeout_s: float = 120.0
    max_retries: int = 3
    backoff_s: float = 1.0
    temperature: float | None = None
    max_tokens: int | None = None
    api_key_env: str | None = None

    @property
    def url(self) -> str:
        base = self.base_url.rstrip("/")
        return base if base.endswith("/chat/completions") else base + "/chat/completions"


def resolve_endpoint(cfg: QueryConfig, environ: Mapping[str, str] | None = None) -> EndpointSettings:
    """Base URL: ``query.base_url``, else ``$DAAAM_LLM_BASE_URL``; model: ``query.model``, else
    ``$DAAAM_LLM_MODEL``, else ``gpt-5-mini``; API key from ``$<query.api_key_env>`` when set."""
    env = os.environ if environ is None else environ
    base_url = cfg.base_url or env.get(ENV_BASE_URL) or None
    if not base_url:
        raise EndpointError(
            f"no LLM endpoint configured: set query.base_url (or {ENV_BASE_URL}) to an OpenAI-compatible "
            "chat-completions server, e.g. --set query.base_url=https://api.openai.com/v1 with OPENAI_API_KEY, "
            "or http://127.0.0.1:8080/v1 for a local llama.cpp / vLLM / Ollama server")
    if not re.match(r"^https?://", base_url):
        raise EndpointError(f"query.base_url '{base_url}' is not an http(s) URL; expected e.g. "
                            "'http://127.0.0.1:8080/v1'")
    model = cfg.model or env.get(ENV_MODEL) or DEFAULT_MODEL
    api_key = env.get(cfg.api_key_env) if cfg.api_key_env else None
    if cfg.max_retries < 0 or cfg.timeout_s <= 0:
        raise EndpointError(f"query.max_retries must be >= 0 and query.timeout_s > 0, found {cfg.max_retries} and "
                            f"{cfg.timeout_s}")
    return EndpointSettings(base_url=base_url, model=model, api_key=api_key or None, timeout_s=cfg.timeout_s,
                            max_retries=cfg.max_retries, backoff_s=cfg.backoff_s, temperature=cfg.temperature,
                            max_tokens=cfg.max_tokens, api_key_env=cfg.api_key_env)


class ChatClient:
    """POST ``{base_url}/chat/completions`` with timeouts and retries (exponential backoff).

    Retried: connection errors, timeouts, HTTP 408/409/429 and 5xx (``Retry-After`` honoured up
    to 30 s). Other HTTP errors fail at once with the server's message.
    """

    def __init__(self, settings: EndpointSettings, sleep: Callable[[float], None] = time.sleep):
        self.settings = settings
        self._sleep = sleep

    def complete(self, messages: Sequence[Mapping[str, Any]], tools_: Sequence[Mapping[str, Any]] | None = None,
                 tool_choice: Any = None) -> dict[str, Any]:
        s = self.settings
        payload: dict[str, Any] = {"model": s.model, "messages": list(messages)}
        if tools_:
            payload["tools"] = list(tools_)
            payload["tool_choice"] = tool_choice or "auto"
        if s.temperature is not None:
            payload["temperature"] = s.temperature
        if s.max_tokens is not None:
            payload["max_tokens"] = s.max_tokens
        body = json.dumps(payload).encode("utf-8")
        headers = {"Content-Type": "application/json", "Accept": "application/json"}
        if s.api_key:
            headers["Authorization"] = f"Bearer {s.api_key}"
        attempts = s.max_retries + 1
        last = ""
        for attempt in range(attempts):
            delay = s.backoff_s * (2 ** attempt)
            try:
                request = urllib.request.Request(s.url, data=body, headers=headers, method="POST")
                with urllib.request.urlopen(request, timeout=s.timeout_s) as response:
                    raw = response.read()
            except urllib.error.HTTPError as exc:
                detail = _error_detail(exc)
                last = f"HTTP {exc.code}{': ' + detail if detail else ''}"
                if exc.code not in (408, 409, 429) and exc.code < 500:
                    hint = ""
                    if exc.code in (401, 403):
                        hint = (f" (check the API key in ${s.api_key_env})" if s.api_key
                                else f" (no API key sent: ${s.api_key_env or '<query.api_key_env>'} is not set)")
                    raise EndpointError(f"LLM endpoint {s.url} answered {last}{hint}") from None
                retry_after = exc.headers.get("Retry-After") if exc.headers else None
                if retry_after and retry_after.strip().replace(".", "", 1).isdigit():
                    delay = min(float(retry_after), 30.0)
            except (urllib.error.URLError, TimeoutError, ConnectionError, HTTPException, OSError) as exc:
                reason = getattr(exc, "reason", exc)
                last = f"{type(reason).__name__}: {reason}" if not isinstance(reason, str) else reason
            else:
                try:
                    doc = json.loads(raw)
                except (json.JSONDecodeError, UnicodeDecodeError):
                    raise EndpointError(f"LLM endpoint {s.url} returned a body that is not JSON: "
                                        f"{raw[:200]!r}") from None
                if not isinstance(doc, dict) or not isinstance(doc.get("choices"), list) or not doc["choices"]:
                    raise EndpointError(f"LLM endpoint {s.url} returned no 'choices': {str(doc)[:300]}")
                return doc
            if attempt + 1 < attempts:
                log.warning("LLM request to %s failed (%s); retry %d/%d in %.1f s", s.url, last, attempt + 1,
                            s.max_retries, delay)
                self._sleep(delay)
        raise EndpointError(f"LLM endpoint {s.url} failed after {attempts} attempt{'s' if attempts != 1 else ''}: "
                            f"{last} (query.timeout_s={s.timeout_s:g}, query.max_retries={s.max_retries})")


def _error_detail(exc: urllib.error.HTTPError) -> str:
    try:
        text = exc.read().decode("utf-8", "replace")
    except Exception:  # the body is only for the message
        return str(exc.reason or "")
    try:
        doc = json.loads(text)
        err = doc.get("error") if isinstance(doc, dict) else None
        if isinstance(err, dict) and err.get("message"):
            return str(err["message"])[:300]
        if isinstance(err, str):
            return err[:300]
    except json.JSONDecodeError:
        pass
    return text.strip()[:300] or str(exc.reason or "")


# -- tools -------------------------------------------------------------------------------------

def _fn(name: str, description: str, properties: dict[str, Any], required: list[str]) -> dict[str, Any]:
    return {"type": "function", "function": {"name": name, "description": description, "parameters": {
        "type": "object", "properties": properties, "required": required, "additionalProperties": False}}}


AT_S = {"type": "number", "minimum": 0, "description": (
    "See only what had been observed by then: seconds from the start of the recording (default: all of it).")}
NUM_POSES = {"type": "integer", "minimum": 1, "maximum": 1000, "description": "How many equally spaced poses."}


def tool_schemas(cfg: QueryConfig | None = None, *, with_time: bool = False) -> list[dict[str, Any]]:
    """The five memory tools of appendix B as OpenAI ``function`` tools.

    ``with_time`` (a server's tools, :mod:`daaam_cli.serve`): every tool also takes ``at_s``
    and ``agent_trajectory`` takes ``num_poses``; the agent loop instead cuts the memory to the
    question's time itself, so its model never sees them."""
    cfg = cfg or QueryConfig()
    schemas = _tool_schemas(cfg)
    if with_time:
        for schema in schemas:
            props = schema["function"]["parameters"]["properties"]
            if schema["function"]["name"] == "agent_trajectory":
                props["num_poses"] = {**NUM_POSES, "description": f"How many equally spaced poses (default "
                                                                  f"{cfg.trajectory_poses})."}
            props["at_s"] = dict(AT_S)
    return schemas


def _tool_schemas(cfg: QueryConfig) -> list[dict[str, Any]]:
    return [
        _fn("semantic_search",
            f"Find the objects whose descriptions best match a natural-language subject (cosine similarity of "
            f"sentence embeddings); returns up to {cfg.top_k} objects with id, description, position_xyz, "
            "observation_timeline, description history, placements, region_id and score.",
            {"query": {"type": "string", "description": "What to look for, e.g. 'a red mug'."},
             "top_k": {"type": "integer", "description": f"How many objects (default {cfg.top_k}).",
                       "minimum": 1, "maximum": 50}},
            ["query"]),
        _fn("fragments_in_radius",
            "List the objects within a radius of a position (nearest first), with the same information as "
            "semantic_search plus distance_m.",
            {"position": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3,
                          "description": "[x, y, z] in metres in the world frame."},
             "radius": {"type": "number", "description": f"Radius in metres (default {cfg.radius_m:g})."}},
            ["position"]),
        _fn("region_information",
            "Summaries of all regions: id, name, description, number of objects, centre position, and the visits "
            "(enter/exit times in seconds from start and entry/exit positions), time spent.",
            {}, []),
        _fn("objects_in_region",
            "semantic_search restricted to the objects of one region.",
            {"region_id": {"type": "integer", "description": "A region id from region_information."},
             "query": {"type": "string", "description": "What to look for."},
             "top_k": {"type": "integer", "description": f"How many objects (default {cfg.top_k}).",
                       "minimum": 1, "maximum": 50}},
            ["region_id", "query"]),
        _fn("agent_trajectory",
            f"The robot's own poses between two times: {cfg.trajectory_poses} equally spaced poses with t_s, "
            "position_xyz and heading_deg.",
            {"start_s": {"type": "number", "description": "Start time, seconds from the start of the recording."},
             "end_s": {"type": "number", "description": "End time, seconds from the start of the recording."}},
            ["start_s", "end_s"]),
    ]


def answer_schema(expected_type: str | None) -> dict[str, Any]:
    """The final ``answer`` tool; with ``expected_type`` its answer field is constrained to that type."""
    answer_by_type: dict[str, dict[str, Any]] = {
        "binary": {"type": "string", "enum": ["yes", "no"]},
        "position": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
        "time": {"type": "number"},
        "duration": {"type": "number"},
        "text": {"type": "string"},
    }
    if expected_type is None:
        type_prop: dict[str, Any] = {"type": "string", "enum": list(ANSWER_TYPES)}
        answer_prop: dict[str, Any] = {"description": "; ".join(f"{t}: {_TYPE_HINT[t]}" for t in ANSWER_TYPES)}
    else:
        type_prop = {"type": "string", "enum": [expected_type]}
        answer_prop = {**answer_by_type[expected_type], "description": _TYPE_HINT[expected_type]}
    return _fn("answer", "Give the final answer to the question (call exactly once, at the end).",
               {"type": type_prop, "answer": answer_prop,
                "reasoning": {"type": "string", "description": "One or two sentences: the evidence used."}},
               ["type", "answer", "reasoning"])


class ToolBox:
    """Executes tool calls against one scene graph.

    The agent's toolbox holds a graph already cut to the question's time. A server's
    (``with_time``) holds the whole graph and takes ``at_s`` (and ``num_poses``) per call, as
    :func:`tool_schemas` with ``with_time`` says; it is strict: an argument no schema names is
    an error, and so is a time past the end of the recording.
    """

    def __init__(self, graph: SceneGraph, embed: tools.EmbedFn, cfg: QueryConfig | None = None, *,
                 with_time: bool = False):
        self.graph = graph
        self.embed = embed
        self.cfg = cfg or QueryConfig()
        self.with_time = with_time
        self.index = tools.FeatureIndex(graph.objects)
        self._schemas = {t["function"]["name"]: t["function"]["parameters"]
                         for t in tool_schemas(self.cfg, with_time=with_time)}

    def _at(self, args: Mapping[str, Any]) -> float | None:
        if not self.with_time or args.get("at_s") is None:
            return None
        at = _float(args, "at_s")
        end = self.graph.duration_s
        if at < 0:
            raise InputError(f"argument 'at_s' must be seconds from the start of the recording (>= 0), found {at:g}")
        if self.graph.agent and at > end + 1e-6:
            raise InputError(f"argument 'at_s' is {at:g} s, past the end of the recording ({end:.2f} s)")
        return at

    def run(self, name: str, args: Mapping[str, Any]) -> Any:
        """The tool's result; a bad argument or unknown tool raises :class:`InputError`."""
        cfg = self.cfg
        schema = self._schemas.get(name)
        if schema is None:
            known = ", ".join(self._schemas) + ("" if self.with_time else ", answer")
            raise InputError(f"unknown tool '{name}'; the tools are: {known}")
        if self.with_time:
            extra = sorted(set(args) - set(schema["properties"]))
            if extra:
                raise InputError(f"tool '{name}' takes no argument {', '.join(repr(k) for k in extra)}; its arguments "
                                 f"are: {', '.join(schema['properties']) or 'none'}")
        at = self._at(args)
        if name == "semantic_search":
            return tools.semantic_search(self.graph, _str(args, "query"), self.embed,
                                         top_k=_int(args, "top_k", cfg.top_k), at_s=at, index=self.index)
        if name == "fragments_in_radius":
            return tools.fragments_in_radius(self.graph, _vec3(args, "position"),
                                             radius_m=_float(args, "radius", cfg.radius_m), at_s=at)
        if name == "region_information":
            return tools.region_information(self.graph, at_s=at)
        if name == "objects_in_region":
            return tools.objects_in_region(self.graph, _int(args, "region_id"), _str(args, "query"), self.embed,
                                           top_k=_int(args, "top_k", cfg.top_k), at_s=at)
        num = _int(args, "num_poses", cfg.trajectory_poses) if self.with_time else cfg.trajectory_poses
        return tools.agent_trajectory(self.graph, _float(args, "start_s"), _float(args, "end_s"),
                                      num_poses=num, at_s=at)


_MISSING = object()


def _arg(args: Mapping[str, Any], key: str, default: Any) -> Any:
    value = args.get(key)
    if value is None:
        value = default
    if value is _MISSING:
        raise InputError(f"missing argument '{key}'")
    return value


def _str(args: Mapping[str, Any], key: str) -> str:
    value = _arg(args, key, _MISSING)
    if not isinstance(value, str) or not value.strip():
        raise InputError(f"argument '{key}' must be a non-empty string, found {value!r}")
    return value


def _int(args: Mapping[str, Any], key: str, default: Any = _MISSING) -> int:
    value = _arg(args, key, default)
    if isinstance(value, str) and re.fullmatch(r"\s*-?\d+\s*", value):
        value = int(value)
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"argument '{key}' must be an integer, found {value!r}")
    return value


def _float(args: Mapping[str, Any], key: str, default: Any = _MISSING) -> float:
    value = _arg(args, key, default)
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise InputError(f"argument '{key}' must be a number, found {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(out):
        raise InputError(f"argument '{key}' must be a finite number, found {value!r}")
    return out


def _vec3(args: Mapping[str, Any], key: str) -> list[float]:
    value = _arg(args, key, _MISSING)
    if isinstance(value, str):
        value = _numbers(value)
    if isinstance(value, Mapping):
        value = [value.get("x"), value.get("y"), value.get("z")]
    try:
        out = [float(v) for v in value]
    except (TypeError, ValueError):
        raise InputError(f"argument '{key}' must be [x, y, z], found {value!r}") from None
    if len(out) != 3:
        raise InputError(f"argument '{key}' must be [x, y, z] (three numbers), found {value!r}")
    return out


def _numbers(text: str) -> list[float]:
    return [float(m) for m in re.findall(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?", text)]


# -- answers -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class TypedAnswer:
    """The agent's final answer: ``type`` one of :data:`ANSWER_TYPES`; ``answer`` ``"yes"``/``"no"``,
    ``[x, y, z]`` (m), seconds from start (time), seconds (duration) or a string."""

    type: str
    answer: Any
    reasoning: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type, "answer": self.answer, "reasoning": self.reasoning}


def parse_typed_answer(obj: Any, expected_type: str | None = None) -> TypedAnswer:
    """Read ``{"type", "answer", "reasoning"}`` leniently (strings for numbers, booleans for binary,
    ``"[1, 2, 3]"`` or ``{"x", "y", "z"}`` for positions, ``"42 s"`` for times).

    With ``expected_type`` the answer is read as that type whatever the model declared.
    Raises :class:`InputError` with what was expected when the value cannot be read.
    """
    if not isinstance(obj, Mapping):
        if expected_type is None:
            raise InputError(f"the answer must be an object {{\"type\", \"answer\", \"reasoning\"}}, found {obj!r}")
        obj = {"answer": obj}
    declared = obj.get("type")
    if isinstance(declared, str):
        declared = declared.strip().lower()
        declared = {"location": "position", "number": "duration", "boolean": "binary", "yes/no": "binary"}.get(
            declared, declared)
    a_type = expected_type or declared
    if a_type not in ANSWER_TYPES:
        raise InputError(f"answer type {obj.get('type')!r} is not one of {', '.join(ANSWER_TYPES)}")
    if "answer" not in obj:
        alt = next((k for k in (a_type, "value", "result") if k in obj), None)
        if alt is None:
            raise InputError(f"the answer object has no 'answer' field (keys: {sorted(obj)})")
        value = obj[alt]
    else:
        value = obj["answer"]
    reasoning = obj.get("reasoning") or ""
    reasoning = reasoning if isinstance(reasoning, str) else json.dumps(reasoning)
    return TypedAnswer(a_type, _coerce_answer(value, a_type), reasoning)


def _coerce_answer(value: Any, a_type: str) -> Any:
    if a_type == "binary":
        if isinstance(value, bool):
            return "yes" if value else "no"
        if isinstance(value, str):
            word = re.sub(r"[^a-z]", " ", value.lower()).split()
            if word and word[0] in ("yes", "true", "y"):
                return "yes"
            if word and word[0] in ("no", "false", "n"):
                return "no"
        raise InputError(f"a binary answer must be 'yes' or 'no', found {value!r}")
    if a_type == "position":
        if isinstance(value, str):
            try:
                value = json.loads(value)
            except json.JSONDecodeError:
                value = _numbers(value)
        if isinstance(value, Mapping):
            value = [value.get(k) for k in ("x", "y", "z")]
        try:
            vec = [float(v) for v in value]
        except (TypeError, ValueError):
            raise InputError(f"a position answer must be [x, y, z] in metres, found {value!r}") from None
        if len(vec) != 3 or not all(math.isfinite(v) for v in vec):
            raise InputError(f"a position answer must be three finite numbers [x, y, z], found {value!r}")
        return vec
    if a_type in ("time", "duration"):
        if isinstance(value, (list, tuple)) and len(value) == 1:
            value = value[0]
        if isinstance(value, str):
            nums = _numbers(value)
            if len(nums) != 1:
                raise InputError(f"a {a_type} answer must be one number of seconds, found {value!r}")
            seconds = nums[0] * (60.0 if re.search(r"\bmin", value.lower()) else 1.0)
            return seconds
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
            raise InputError(f"a {a_type} answer must be a number of seconds, found {value!r}")
        return float(value)
    return value if isinstance(value, str) else json.dumps(value)


def _json_in_text(text: str) -> Any:
    """The first JSON object in ``text`` (fenced or bare), or None."""
    fenced = re.search(r"```(?:json)?\s*(\{.*?\})\s*```", text, re.DOTALL)
    candidates = [fenced.group(1)] if fenced else []
    start = text.find("{")
    if start >= 0:
        candidates.append(text[start: text.rfind("}") + 1])
    for c in candidates:
        try:
            return json.loads(c)
        except json.JSONDecodeError:
            continue
    return None


# -- the loop ----------------------------------------------------------------------------------

@dataclass
class AgentResult:
    question: str
    prompt: str
    at_s: float | None
    expected_type: str | None
    answer: TypedAnswer | None
    status: str  # answered | no_answer
    trace: list[dict[str, Any]]
    usage: dict[str, int]
    steps: int
    model: str
    base_url: str
    elapsed_s: float
    requests: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": RESULT_FORMAT,
            "schema_version": RESULT_SCHEMA_VERSION,
            "question": self.question,
            "prompt": self.prompt,
            "at_s": self.at_s,
            "temporal_filtering": self.at_s is not None,
            "expected_type": self.expected_type,
            "status": self.status,
            "answer": None if self.answer is None else self.answer.to_dict(),
            "units": {"time": "s from start", "duration": "s", "position": "m (world frame)"},
            "endpoint": {"base_url": self.base_url, "model": self.model},
            "steps": self.steps,
            "usage": self.usage,
            "elapsed_s": round(self.elapsed_s, 3),
            "trace": self.trace,
        }


def question_time_s(question: str) -> float | None:
    """The current time (seconds from start) from a "The current time is … seconds from start" prefix."""
    m = CURRENT_TIME_PREFIX.search(question)
    return float(m.group(1)) if m else None


def prompt_context(graph: SceneGraph, at_s: float | None) -> tuple[float, list[float] | None]:
    """(current time s, robot position [x, y, z] or None) for the prompt: ``at_s``, else the end of
    the recording; the last pose by then."""
    now = at_s if at_s is not None else (graph.duration_s or max((o.last_seen_s for o in graph.objects),
                                                                    default=0.0))
    poses = [a for a in graph.agent if a.t_s <= now] or graph.agent[:1]
    return float(now), ([float(x) for x in poses[-1].position_xyz] if poses else None)


def build_prompt(graph: SceneGraph | Any, question: str, at_s: float | None, expected_type: str | None) -> str:
    """The user message: DAAAM's prefix (current time, robot position) unless present, then the question.
    ``graph``: the scene graph, or a running server's memory (its ``prompt_context``)."""
    text = question.strip()
    if question_time_s(text) is None:
        now, xyz = prompt_context(graph, at_s) if isinstance(graph, SceneGraph) else graph.prompt_context(at_s)
        here = "" if xyz is None else " and you are located at [" + ", ".join(f"{x:.2f}" for x in xyz) + "]"
        text = f"The current time is {now:.2f} seconds from start{here}. \n {text}"
    if expected_type is not None:
        text += f"\n\nAnswer type: {expected_type} ({_TYPE_HINT[expected_type]})."
    return text


def _add_usage(total: dict[str, int], usage: Any) -> None:
    if not isinstance(usage, Mapping):
        return
    for key, value in usage.items():
        if isinstance(value, bool):
            continue
        if isinstance(value, int):
            total[key] = total.get(key, 0) + value
        elif isinstance(value, Mapping):
            for sub, v in value.items():
                if isinstance(v, int) and not isinstance(v, bool):
                    total[f"{key}.{sub}"] = total.get(f"{key}.{sub}", 0) + v


def _parse_arguments(raw: Any) -> dict[str, Any]:
    if raw is None or raw == "":
        return {}
    if isinstance(raw, Mapping):
        return dict(raw)
    if not isinstance(raw, str):
        raise InputError(f"tool arguments must be a JSON object, found {raw!r}")
    try:
        parsed = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise InputError(f"tool arguments are not valid JSON ({exc.msg} at column {exc.colno}): {raw[:200]!r}") \
            from None
    if not isinstance(parsed, dict):
        raise InputError(f"tool arguments must be a JSON object, found {raw[:200]!r}")
    return parsed


def _compact(result: Any) -> str:
    return json.dumps(result, separators=(",", ":"), default=json_default)


def run_agent(graph: SceneGraph | Any, question: str, embed: tools.EmbedFn | None, cfg: QueryConfig | None = None, *,
              at_s: float | None = None, expected_type: str | None = None, client: ChatClient | None = None,
              temporal_filtering: bool = True) -> AgentResult:
    """Answer ``question`` with the tool-calling loop.

    ``graph``: the scene graph (with ``embed``, the query embedder), or a running server's
    memory (:class:`daaam_cli.serve.client.RemoteMemory`: its ``toolbox(at_s, cfg)`` and
    ``prompt_context(at_s)``; ``embed`` unused).

    ``at_s``: the question's current time in seconds from start (None: read from a
    "The current time is … seconds from start" prefix, else the end of the recording). With
    ``temporal_filtering`` the tools see only ``graph.at(at_s)``. ``expected_type`` (one of
    :data:`ANSWER_TYPES`) tells the model the answer type, as DAAAM's evaluation does.
    """
    cfg = cfg or QueryConfig()
    if expected_type is not None and expected_type not in ANSWER_TYPES:
        raise InputError(f"answer type '{expected_type}' is unknown; expected one of {', '.join(ANSWER_TYPES)}")
    if cfg.max_steps < 1:
        raise InputError(f"query.max_steps must be at least 1, found {cfg.max_steps}")
    client = client or ChatClient(resolve_endpoint(cfg))
    if at_s is None:
        at_s = question_time_s(question)
    cut_at = at_s if temporal_filtering else None
    if isinstance(graph, SceneGraph):
        toolbox: Any = ToolBox(graph.at(cut_at) if cut_at is not None else graph, embed, cfg)
        prompt = build_prompt(graph, question, at_s, expected_type)
    else:  # a running server's memory (daaam_cli.serve.client.RemoteMemory)
        toolbox = graph.toolbox(cut_at, cfg)
        prompt = build_prompt(graph, question, at_s, expected_type)
    all_tools = [*tool_schemas(cfg), answer_schema(expected_type)]
    messages: list[dict[str, Any]] = [{"role": "system", "content": _SYSTEM_PROMPT},
                                      {"role": "user", "content": prompt}]
    trace: list[dict[str, Any]] = []
    usage: dict[str, int] = {}
    answer: TypedAnswer | None = None
    started = time.monotonic()
    step = 0
    for step in range(1, cfg.max_steps + 1):
        last = step == cfg.max_steps
        if last:  # the final turn may only answer
            response = client.complete(messages, [all_tools[-1]], tool_choice="required")
        else:
            response = client.complete(messages, all_tools)
        _add_usage(usage, response.get("usage"))
        choice = response["choices"][0] if isinstance(response["choices"][0], Mapping) else {}
        message = choice.get("message") or {}
        content = message.get("content") or ""
        calls = message.get("tool_calls") or []
        if not isinstance(calls, list):
            calls = []
        assistant: dict[str, Any] = {"role": "assistant", "content": content}
        normalised = []
        for i, call in enumerate(calls):
            fn = call.get("function") or {} if isinstance(call, Mapping) else {}
            raw_args = fn.get("arguments")
            normalised.append({
                "id": (call.get("id") if isinstance(call, Mapping) else None) or f"call_{step}_{i}",
                "type": "function",
                "function": {"name": str(fn.get("name") or ""),
                             "arguments": raw_args if isinstance(raw_args, str) else json.dumps(raw_args or {})},
            })
        if normalised:
            assistant["tool_calls"] = normalised
            assistant["content"] = content or None  # OpenAI's form of a tool-call-only turn
        messages.append(assistant)
        if content:
            trace.append({"step": step, "assistant": content})
        if not normalised:
            answer = _answer_from_content(content, expected_type)
            if answer is not None:
                trace.append({"step": step, "tool": "answer", "arguments": answer.to_dict(), "source": "content"})
                break
            messages.append({"role": "user", "content": "Call the `answer` tool now with your final answer "
                                                        "(type, answer, reasoning)."})
            continue
        for call in normalised:
            name = call["function"]["name"]
            entry: dict[str, Any] = {"step": step, "tool": name}
            t0 = time.monotonic()
            try:
                args = _parse_arguments(call["function"]["arguments"])
                entry["arguments"] = args
                if name == "answer":
                    candidate = parse_typed_answer(args, expected_type)
                    result: Any = {"ok": True}
                    answer = candidate if answer is None else answer
                else:
                    result = toolbox.run(name, args)
                entry["result"] = result
            except DaaamError as exc:
                entry.setdefault("arguments", call["function"]["arguments"])
                entry["error"] = str(exc)
                result = {"error": str(exc)}
            entry["elapsed_s"] = round(time.monotonic() - t0, 4)
            trace.append(entry)
            messages.append({"role": "tool", "tool_call_id": call["id"], "content": _compact(result)})
        if answer is not None:
            break
    return AgentResult(question=question, prompt=prompt, at_s=at_s, expected_type=expected_type, answer=answer,
                       status="answered" if answer is not None else "no_answer", trace=trace, usage=usage,
                       steps=step, model=client.settings.model, base_url=client.settings.base_url,
                       elapsed_s=time.monotonic() - started)


def _answer_from_content(content: str, expected_type: str | None) -> TypedAnswer | None:
    """A final answer given as plain content instead of an ``answer`` call (JSON object or bare value)."""
    if not content.strip():
        return None
    obj = _json_in_text(content)
    if isinstance(obj, dict):
        try:
            return parse_typed_answer(obj, expected_type)
        except InputError:
            pass
    if expected_type in (None, "text"):
        return TypedAnswer("text", content.strip(), "")
    try:
        return TypedAnswer(expected_type, _coerce_answer(content.strip(), expected_type), "")
    except InputError:
        return None
