"""The tool-calling agent against a scripted OpenAI-compatible server on 127.0.0.1 (real HTTP client)."""

from __future__ import annotations

import json

import pytest
from fake_llm_server import FakeLLMServer, answer, content, tool_call
from memory_graph import build_graph, save_run

from daaam_cli.errors import EndpointError, InputError
from daaam_cli.query.agent import ChatClient, EndpointSettings, parse_typed_answer, resolve_endpoint, run_agent
from daaam_cli.query.config import QueryConfig

TOOL_NAMES = {"semantic_search", "fragments_in_radius", "region_information", "objects_in_region",
              "agent_trajectory", "answer"}


@pytest.fixture(scope="module")
def graph():
    return build_graph()


@pytest.fixture(scope="module")
def embed(graph):
    from daaam_cli.query.embedding import query_embedder

    return query_embedder(graph)


@pytest.fixture(scope="module")
def run(graph, tmp_path_factory):
    return save_run(graph, tmp_path_factory.mktemp("agent") / "run")


@pytest.fixture(autouse=True)
def _no_llm_env(monkeypatch):
    for name in ("DAAAM_LLM_BASE_URL", "DAAAM_LLM_MODEL", "OPENAI_API_KEY"):
        monkeypatch.delenv(name, raising=False)


def _client(server: FakeLLMServer, **kw) -> ChatClient:
    return ChatClient(EndpointSettings(base_url=server.base_url, model="test-model", timeout_s=5,
                                       **{"max_retries": 2, "backoff_s": 0.0, **kw}))


def _tool_messages(request: dict) -> list[dict]:
    return [m for m in request["messages"] if m["role"] == "tool"]


def test_scripted_tool_calls_through_the_cli(daaam, run, tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", "sk-test")
    script = [tool_call("semantic_search", {"query": "red mug"}),
              tool_call("agent_trajectory", {"start_s": 0, "end_s": 18}),
              answer("position", [3.1, 1.0, 0.8], "the mug was seen last at 19 s")]
    out = tmp_path / "answer.json"
    with FakeLLMServer(script) as server:
        rc, stdout, err = daaam("query", run, "Where did you last see the red mug?", "--at", "18", "--type",
                                "position", "--out", out, "--set", f"query.base_url={server.base_url}",
                                "--set", "query.model=test-model")
    assert rc == 0, err
    assert "3.10, 1.00, 0.80" in stdout
    first, second, third = server.requests
    assert server.paths == ["/v1/chat/completions"] * 3
    assert server.headers[0]["Authorization"] == "Bearer sk-test"
    assert first["model"] == "test-model"
    assert {t["function"]["name"] for t in first["tools"]} == TOOL_NAMES
    answer_tool = next(t for t in first["tools"] if t["function"]["name"] == "answer")
    assert answer_tool["function"]["parameters"]["properties"]["type"]["enum"] == ["position"]
    user = first["messages"][1]["content"]
    assert user.startswith("The current time is 18.00 seconds from start and you are located at [1.80, 0.90, 0.00].")
    assert "Where did you last see the red mug?" in user
    # the tool result of turn 1 arrives in the request of turn 2, answering the call by its id
    (search_msg,) = _tool_messages(second)
    assert search_msg["tool_call_id"] == "call_semantic_search"
    hits = json.loads(search_msg["content"])
    assert hits[0]["id"] in (1, 6) and {h["id"] for h in hits} >= {1, 6}
    assistant = second["messages"][2]
    assert assistant["role"] == "assistant" and assistant["tool_calls"][0]["function"]["name"] == "semantic_search"
    poses = json.loads(_tool_messages(third)[1]["content"])
    assert len(poses) == 10 and poses[-1]["t_s"] == 18.0
    saved = json.loads(out.read_text())
    assert saved["format"] == "daaam.query" and saved["status"] == "answered"
    assert saved["answer"] == {"type": "position", "answer": [3.1, 1.0, 0.8],
                               "reasoning": "the mug was seen last at 19 s"}
    assert saved["at_s"] == 18.0 and saved["temporal_filtering"] is True
    assert [t["tool"] for t in saved["trace"]] == ["semantic_search", "agent_trajectory", "answer"]
    assert saved["trace"][0]["arguments"] == {"query": "red mug"}
    assert saved["usage"] == {"prompt_tokens": 300, "completion_tokens": 30, "total_tokens": 330}
    assert saved["endpoint"] == {"base_url": server.base_url, "model": "test-model"}


def test_default_output_goes_to_run_query(daaam, run, tmp_path):
    with FakeLLMServer([answer("binary", "yes")]) as server:
        rc, stdout, err = daaam("query", run, "Did you see a plant?", "--json",
                                "--set", f"query.base_url={server.base_url}")
    assert rc == 0, err
    doc = json.loads(stdout)
    assert doc["answer"]["answer"] == "yes" and doc["endpoint"]["model"] == "gpt-5-mini"
    assert "Authorization" not in server.headers[0]
    saved = sorted((run / "query").glob("*.json"))
    assert saved and json.loads(saved[-1].read_text())["question"] == "Did you see a plant?"


def test_memory_is_cut_at_the_question_time(graph, embed):
    script = [tool_call("semantic_search", {"query": "chair", "top_k": 10}),
              tool_call("region_information", {}), answer("binary", "no")]
    with FakeLLMServer(script) as server:
        result = run_agent(graph, "Did you see a chair?", embed, at_s=5.0, client=_client(server))
    hits = json.loads(_tool_messages(server.requests[1])[0]["content"])
    assert {h["id"] for h in hits} == {1, 3, 5}
    assert [r["name"] for r in json.loads(_tool_messages(server.requests[2])[1]["content"])] == ["kitchen"]
    assert result.answer.answer == "no"
    # the prefix of the question sets the time when none is given
    with FakeLLMServer([tool_call("semantic_search", {"query": "chair"}), answer("binary", "yes")]) as server:
        result = run_agent(graph, "The current time is 9.00 seconds from start. \n Did you see a chair?", embed,
                           client=_client(server))
    assert result.at_s == 9.0
    assert 2 in {h["id"] for h in json.loads(_tool_messages(server.requests[1])[0]["content"])}
    assert server.requests[0]["messages"][1]["content"].count("current time") == 1


def test_malformed_tool_calls_are_reported_back_to_the_model(graph, embed):
    script = [tool_call("semantic_search", "{not json"),
              tool_call("fly_to_the_moon", {}),
              tool_call("fragments_in_radius", {"position": [1, 2]}),
              tool_call("objects_in_region", {"region_id": 9, "query": "mug"}),
              answer("position", "somewhere over there"),
              answer("position", "[1, 2, 3]")]
    with FakeLLMServer(script) as server:
        result = run_agent(graph, "Where is the mug?", embed, expected_type="position", client=_client(server))
    errors = [json.loads(_tool_messages(server.requests[i])[-1]["content"])["error"] for i in range(1, 6)]
    assert "not valid JSON" in errors[0]
    assert "unknown tool 'fly_to_the_moon'" in errors[1] and "semantic_search" in errors[1]
    assert "[x, y, z]" in errors[2]
    assert "region 9 does not exist" in errors[3]
    assert "position answer" in errors[4]
    assert result.answer.answer == [1.0, 2.0, 3.0] and result.status == "answered"
    assert sum(1 for t in result.trace if "error" in t) == 5


def test_answer_in_plain_content_and_the_forced_last_turn(graph, embed):
    reply = content('Here it is:\n```json\n{"type": "binary", "answer": "Yes.", "reasoning": "seen at 8 s"}\n```')
    with FakeLLMServer([reply]) as server:
        result = run_agent(graph, "Did you see a chair?", embed, client=_client(server))
    assert result.answer.to_dict() == {"type": "binary", "answer": "yes", "reasoning": "seen at 8 s"}
    cfg = QueryConfig(max_steps=2)
    with FakeLLMServer([tool_call("region_information", {}), content("I am not sure.")]) as server:
        result = run_agent(graph, "How long were you in the kitchen?", embed, cfg, expected_type="duration",
                           client=_client(server))
    last = server.requests[-1]
    assert [t["function"]["name"] for t in last["tools"]] == ["answer"] and last["tool_choice"] == "required"
    assert result.answer is None and result.status == "no_answer"


def test_server_errors_are_retried_then_fail(graph, embed):
    with FakeLLMServer([500, 503, answer("time", "12.5 s")]) as server:
        result = run_agent(graph, "When did you see the person?", embed, expected_type="time",
                           client=_client(server))
    assert result.answer.answer == 12.5 and len(server.requests) == 3
    with FakeLLMServer([500, 500, 500, 500]) as server:
        with pytest.raises(EndpointError, match=r"failed after 3 attempts: HTTP 500: scripted failure 500"):
            run_agent(graph, "When?", embed, client=_client(server))
    assert len(server.requests) == 3
    with FakeLLMServer([400]) as server:
        with pytest.raises(EndpointError, match="answered HTTP 400"):
            run_agent(graph, "When?", embed, client=_client(server))
    assert len(server.requests) == 1


def test_server_failure_through_the_cli_is_one_line(daaam, run):
    with FakeLLMServer([500] * 3) as server:
        rc, _, err = daaam("query", run, "Where is the mug?", "--set", f"query.base_url={server.base_url}",
                           "--set", "query.max_retries=1", "--set", "query.backoff_s=0")
    assert rc == 2 and "failed after 2 attempts" in err
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "HTTP 500" in errors[0]  # one error line (after one retry warning)
    assert "WARNING" in err


def test_no_endpoint_configured(daaam, run):
    rc, out, err = daaam("query", run, "Where is the mug?")
    assert rc == 2 and out == ""
    assert err.strip().startswith("error: no LLM endpoint configured: set query.base_url (or DAAAM_LLM_BASE_URL)")
    assert len(err.strip().splitlines()) == 1
    with pytest.raises(EndpointError, match="no LLM endpoint"):
        resolve_endpoint(QueryConfig())
    env = {"DAAAM_LLM_BASE_URL": "http://127.0.0.1:9/v1", "DAAAM_LLM_MODEL": "qwen", "MY_KEY": "k"}
    s = resolve_endpoint(QueryConfig(api_key_env="MY_KEY"), env)
    assert (s.url, s.model, s.api_key) == ("http://127.0.0.1:9/v1/chat/completions", "qwen", "k")
    assert resolve_endpoint(QueryConfig(base_url="http://h/v1/", model="m"), env).url == "http://h/v1/chat/completions"


def test_connection_refused_is_retried(graph, embed):
    client = ChatClient(EndpointSettings(base_url="http://127.0.0.1:9/v1", model="m", timeout_s=1, max_retries=1,
                                         backoff_s=0.0))
    with pytest.raises(EndpointError, match="failed after 2 attempts"):
        run_agent(graph, "When?", embed, client=client)


@pytest.mark.parametrize("obj, expected_type, value", [
    ({"type": "binary", "answer": True}, None, "yes"),
    ({"type": "binary", "answer": "No, I did not."}, None, "no"),
    ({"type": "location", "answer": "[1, 2.5, -3]"}, None, [1.0, 2.5, -3.0]),
    ({"type": "position", "answer": {"x": 1, "y": 2, "z": 3}}, None, [1.0, 2.0, 3.0]),
    ({"type": "time", "answer": "42.5"}, None, 42.5),
    ({"type": "duration", "answer": "2 minutes"}, None, 120.0),
    ({"type": "text", "answer": 3}, None, "3"),
    ({"answer": "7 s"}, "time", 7.0),
    ("yes", "binary", "yes"),
])
def test_parse_typed_answer(obj, expected_type, value):
    assert parse_typed_answer(obj, expected_type).answer == value


@pytest.mark.parametrize("obj, expected_type, message", [
    ({"type": "colour", "answer": "red"}, None, "not one of"),
    ({"type": "binary", "answer": "maybe"}, None, "'yes' or 'no'"),
    ({"type": "position", "answer": [1, 2]}, None, "three finite numbers"),
    ({"type": "time"}, None, "no 'answer'"),
])
def test_parse_typed_answer_rejects(obj, expected_type, message):
    with pytest.raises(InputError, match=message):
        parse_typed_answer(obj, expected_type)


def _questions(path):
    prefix = "The current time is {:.2f} seconds from start and you are located at [0.00, 0.00, 0.00]. \n "
    items = [
        ("SHORT_a", "binary", prefix.format(10) + "Did you see a blue chair?", {"text": ["yes", "yes"]}, {}),
        ("SHORT_b", "position", prefix.format(19) + "Where did you last see the red mug?",
         {"position": [3.0, 1.0, 0.8]}, {}),
        ("SHORT_c", "time", prefix.format(18) + "When did you last see the plant?",
         {"text": ["0.1 minutes ago"], "time": 0.1}, {}),
        ("SHORT_d", "duration", "How long were you in the kitchen?", {"text": ["0.2 minutes"], "duration": 0.2},
         {"start_time": 1700000000.0, "current_time": 1700000020.0}),
        ("SHORT_e", "text", prefix.format(20) + "How many mugs did you see?", {"text": ["2"], "count": 2}, {}),
    ]
    data = [{"id": i, "type": t, "question": q, "answers": a, "length_category": "FULL_SEQUENCE", **extra}
            for i, t, q, a, extra in items]
    path.write_text(json.dumps({"version": 0.1, "data": data}))
    return path


def test_eval_run_scores_with_the_daaam_protocol(daaam, run, tmp_path):
    questions = _questions(tmp_path / "questions.json")
    script = [answer("binary", "yes"),
              tool_call("semantic_search", {"query": "red mug"}), answer("position", [3.1, 1.0, 0.8]),
              answer("time", 15.0),
              answer("duration", 12.0),
              answer("text", "I saw two mugs.")]
    out = tmp_path / "eval"
    with FakeLLMServer(script) as server:
        rc, stdout, err = daaam("eval", "run", run, "--questions", questions, "--out", out, "--json",
                                "--set", f"query.base_url={server.base_url}")
    assert rc == 0, err
    doc = json.loads(stdout)
    m = doc["metrics"]["ALL"]
    assert m["binary_accuracy"] == 1.0 and m["num_binary_accuracy"] == 1
    assert m["spatial_error"] == pytest.approx(0.1)
    # time: (18 - 15) s / 60 = 0.05 min ago vs 0.1 → 0.05; duration: 12 s = 0.2 min → 0
    assert m["time_error"] == pytest.approx(0.05) and m["duration_error"] == pytest.approx(0.0)
    assert m["temporal_error"] == pytest.approx(0.025)
    assert m["num_text_unjudged"] == 1 and doc["protocol"] == "daaam" and doc["answer_type_given"] is True
    assert doc["extra"]["text_match_accuracy"] == 1.0
    assert doc["run"]["usage"]["total_tokens"] == 6 * 110
    # each question saw the memory at its own time, and was told its type
    users = [r["messages"][1]["content"] for r in server.requests]
    assert users[0].startswith("The current time is 10.00") and "Answer type: binary" in users[0]
    assert users[4].startswith("The current time is 20.00 seconds from start and you are located at [2.00, 1.00")
    assert {h["id"] for h in json.loads(_tool_messages(server.requests[2])[0]["content"])} == {1, 2, 3, 4, 5, 6}
    traces = json.loads((out / "traces.json").read_text())["questions"]
    assert [t["id"] for t in traces] == ["SHORT_a", "SHORT_b", "SHORT_c", "SHORT_d", "SHORT_e"]
    assert traces[1]["trace"][0]["tool"] == "semantic_search" and traces[1]["score"]["position_error"] > 0
    assert json.loads((out / "metrics.json").read_text())["metrics"] == doc["metrics"]
    # the predictions file is DAAAM's result layout and scores the same with `daaam eval navqa`
    rc, stdout, err = daaam("eval", "navqa", "--questions", questions, "--predictions", out / "predictions.json",
                            "--protocol", "daaam", "--json")
    assert rc == 0, err
    again = json.loads(stdout)["metrics"]["ALL"]
    for key in ("binary_accuracy", "spatial_error", "duration_error", "num_questions"):
        assert again[key] == pytest.approx(m[key])


def test_eval_run_limit_and_failures(daaam, run, tmp_path):
    questions = _questions(tmp_path / "questions.json")
    with FakeLLMServer([answer("binary", "no"), answer("position", [0, 0, 0])]) as server:
        rc, stdout, err = daaam("eval", "run", run, "--questions", questions, "--limit", "2", "--out",
                                tmp_path / "a", "--set", f"query.base_url={server.base_url}")
    assert rc == 0, err
    assert "NaVQA" in stdout and len(server.requests) == 2
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())["metrics"]["ALL"]
    assert metrics["num_questions"] == 2 and metrics["binary_accuracy"] == 0.0
    with FakeLLMServer([500] * 10) as server:
        rc, _, err = daaam("eval", "run", run, "--questions", questions, "--out", tmp_path / "b",
                           "--set", f"query.base_url={server.base_url}", "--set", "query.max_retries=0")
    assert rc == 2 and "3 questions in a row failed" in err
    partial = json.loads((tmp_path / "b" / "predictions.json").read_text())
    assert [r["response"] for r in partial["responses"]] == [None, None, None]
    rc, _, err = daaam("eval", "run", run, "--questions", tmp_path / "missing.json",
                       "--set", "query.base_url=http://127.0.0.1:9/v1")
    assert rc == 2 and "does not exist" in err
