"""`daaam eval navqa`: both peers' scoring (REFERENCE.md 2.5 remembr, 2.7 daaam) on the real
NaVQA / OC-NaVQA question files, with predictions whose scores are worked out by hand below."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from conftest import shared_data

from daaam_cli.errors import InputError
from daaam_cli.evaluate.navqa import (
    ScoringSettings,
    evaluate_navqa,
    load_annotations,
    load_questions,
)

OC_SEQ0 = "oc_navqa/questions/0/human_qa_fullseq_v2_seconds.json"
OC_CSV = "oc_navqa/oc-navqa_data.csv"

# Real OC-NaVQA questions of CODa sequence 0 (the `current time` is the question prefix's, seconds from start).
L_TIME = "LONG_5a6cef0c-175d-4779-bfd4-f7b193fb9039"    # time, GT 4.04 min ago, current 795.52 s
L_DUR = "LONG_cbe5ca33-b001-47c4-9397-aca6d275e5e4"     # duration, GT 2.3 min
L_POS = "LONG_115fe136-a8ee-43f7-858d-a0a357c03fad"     # position: JSON GT [-101.015498, 173.706834, -2.452726],
#                                                         CSV GT Response [-79.63485, 78.74828, -0.5517232]
L_POS2 = "LONG_7213d1b5-0f7a-4361-b779-c6689042ae8a"    # position, CSV GT [-67.114525, 95.044365, -0.68439513]
L_BIN = "LONG_82e9a231-76cf-446e-9a04-4afd6c831b2d"     # binary, GT "no"
M_TEXT = "MEDIUM_3373f674-4a26-465b-9a08-8ca73651a0af"  # text
M_TIME = "MEDIUM_254c3f52-e4ed-4828-ba85-42a500ff8676"  # time, GT 1.77 min ago, current 538.91 s
S_YES = "SHORT_103d708a-b002-415c-ab49-ff02f654c490"    # binary, GT "yes"
S_YES2 = "SHORT_21548fa5-15ca-4f06-923e-a99b0fb2253a"   # binary, GT "yes"
S_TIME = "SHORT_37a3097f-a357-4af3-8a84-244e1b767ddf"   # time, GT 1.08 min ago, current 617.76 s
SUBSET = [L_TIME, L_DUR, L_POS, L_BIN, M_TEXT, M_TIME, S_YES, S_YES2, S_TIME]

CSV_POS = [-79.63485, 78.74828, -0.5517232]
JSON_POS = [-101.015498, 173.706834, -2.452726]


def subset_file(tmp_path: Path, ids: list[str], name: str = "questions.json") -> Path:
    """A question file holding the real items ``ids`` of sequence 0, copied verbatim."""
    doc = json.loads(shared_data(OC_SEQ0).read_text())
    items = {item["id"]: item for item in doc["data"]}
    path = tmp_path / name
    path.write_text(json.dumps({"version": doc["version"], "data": [items[i] for i in ids]}))
    return path


def write(tmp_path: Path, name: str, doc: object) -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def shifted(xyz: list[float], d: list[float]) -> list[float]:
    return [a + b for a, b in zip(xyz, d, strict=True)]


# -- daaam protocol (REFERENCE 2.7) -------------------------------------------------------------

def test_daaam_protocol_by_hand(tmp_path):
    questions = subset_file(tmp_path, SUBSET)
    preds = write(tmp_path, "seed0.json", {
        L_TIME: 555.52,                        # (795.52 - 555.52)/60 = 4.00 min ago → |4.04 - 4.00| = 0.04
        L_DUR: 150,                            # 150 s = 2.5 min → |2.3 - 2.5| = 0.2
        L_POS: shifted(CSV_POS, [3, 4, 0]),    # 3-4-5 from the CSV's corrected GT → 5 m
        L_BIN: "No",                           # lower/strip → "no" == "no" → correct
        M_TEXT: "a blue puffer jacket",        # text: stored, not judged
        # M_TIME missing → 0 s → (538.91 - 0)/60 = 8.9818333 → |1.77 - 8.9818333| = 7.2118333
        S_YES: "no",                           # wrong
        # S_YES2 missing → "unknown" → wrong
        S_TIME: {"answer": 497.76, "reasoning": "…"},  # (617.76 - 497.76)/60 = 2.0 → |1.08 - 2.0| = 0.92
    })
    doc = evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("daaam"),
                         annotations_path=shared_data(OC_CSV))
    assert doc["protocol"] == "daaam" and doc["answer_type_given"] is True and doc["temporal_filtering"] is True
    m = doc["metrics"]
    a = m["ALL"]
    assert a["binary_accuracy"] == pytest.approx(1 / 3) and a["num_binary_accuracy"] == 3
    assert a["question_accuracy"] == pytest.approx(1 / 3)  # no text judge: binary only
    assert a["spatial_error"] == pytest.approx(5.0) and a["num_spatial_error"] == 1
    assert a["temporal_error"] == pytest.approx((0.04 + 0.2 + 7.2118333 + 0.92) / 4, abs=1e-6)
    assert a["time_error"] == pytest.approx((0.04 + 7.2118333 + 0.92) / 3, abs=1e-6)
    assert a["duration_error"] == pytest.approx(0.2)
    assert (a["num_questions"], a["num_binary"], a["num_position"], a["num_time"], a["num_duration"],
            a["num_text"]) == (9, 3, 1, 3, 1, 1)
    assert a["num_missing"] == 2 and a["num_text_unjudged"] == 1 and a["num_invalid"] == 0
    # per length bucket (the id's LONG/MEDIUM/SHORT)
    assert set(m) == {"ALL", "LONG", "MEDIUM", "SHORT"}
    assert m["LONG"]["binary_accuracy"] == 1.0 and m["LONG"]["spatial_error"] == pytest.approx(5.0)
    assert m["LONG"]["temporal_error"] == pytest.approx((0.04 + 0.2) / 2)
    assert m["MEDIUM"]["binary_accuracy"] is None and m["MEDIUM"]["num_binary_accuracy"] == 0
    assert m["MEDIUM"]["temporal_error"] == pytest.approx(7.2118333, abs=1e-6)
    assert m["SHORT"]["binary_accuracy"] == 0.0 and m["SHORT"]["num_binary_accuracy"] == 2
    assert m["SHORT"]["temporal_error"] == pytest.approx(0.92)
    assert m["SHORT"]["spatial_error"] is None


def test_daaam_missing_position_is_origin_and_json_gt_without_csv(tmp_path):
    questions = subset_file(tmp_path, [L_POS, L_POS2])
    preds = write(tmp_path, "p.json", {L_POS: shifted(JSON_POS, [0, 3, 4])})  # L_POS2 missing → [0, 0, 0]
    doc = evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("daaam"))
    # without --annotations the JSON's GT is used: L_POS error 5; L_POS2 = |JSON GT - 0| = its norm
    json_pos2 = [-75.063807, 95.2151665, -2.468178]
    assert doc["metrics"]["ALL"]["spatial_error"] == pytest.approx((5.0 + math.hypot(*json_pos2)) / 2)
    # with the CSV the GT moves (REFERENCE 2.7b: the CSV wins): L_POS is now far off
    doc = evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("daaam"),
                         annotations_path=shared_data(OC_CSV))
    csv_pos2 = [-67.114525, 95.044365, -0.68439513]
    expected = (math.dist(CSV_POS, shifted(JSON_POS, [0, 3, 4])) + math.hypot(*csv_pos2)) / 2
    assert doc["metrics"]["ALL"]["spatial_error"] == pytest.approx(expected)


def test_daaam_wrong_shape_position_is_inf_and_left_out(tmp_path):
    questions = subset_file(tmp_path, [L_POS, L_POS2])
    preds = write(tmp_path, "p.json", {L_POS: [1.0, 2.0], L_POS2: [-67.114525, 95.044365, 1.31560487]})  # 2 m off
    doc = evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("daaam"),
                         annotations_path=shared_data(OC_CSV))
    a = doc["metrics"]["ALL"]
    assert a["spatial_error"] == pytest.approx(2.0) and a["num_spatial_error"] == 1 and a["num_invalid"] == 1


def test_answer_type_given_flag(tmp_path):
    questions = subset_file(tmp_path, [L_BIN, L_TIME])
    preds = write(tmp_path, "p.json", {L_BIN: {"type": "text", "answer": "no"}, L_TIME: "I do not know"})
    # type not given: a declared/evident type other than the annotated one is a wrong-type answer,
    # scored like a missing one: "unknown" (wrong) and 0 s → |4.04 - 795.52/60| = 9.2186667
    doc = evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("daaam", answer_type_given=False))
    a = doc["metrics"]["ALL"]
    assert doc["answer_type_given"] is False
    assert a["num_wrong_type"] == 2 and a["binary_accuracy"] == 0.0
    assert a["temporal_error"] == pytest.approx(795.52 / 60 - 4.04)
    # type given: the agent answered the annotated type, so a contradicting declaration is bad input
    with pytest.raises(InputError, match=f"entry '{L_BIN}' declares type 'text'"):
        evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("daaam", answer_type_given=True))


def test_daaam_result_files_pool_by_seed_and_skip_failed_calls(tmp_path):
    questions = subset_file(tmp_path, [L_BIN, S_YES, L_POS])
    # DAAAM writes one file per (sequence, seed); a failed agent call has "response": null
    r0 = write(tmp_path, "navqa_eval_seq_0_0_20260101_000000.json", {"version": "0.2", "metadata": {"seed_id": 0},
               "responses": [{"id": L_BIN, "type": "binary", "response": {"answer": "no", "reasoning": ""}},
                             {"id": S_YES, "type": "binary", "response": None, "error": {"exception": "timeout"}},
                             {"id": L_POS, "type": "position",
                              "response": {"answer": shifted(CSV_POS, [0, 0, 2]), "reasoning": ""}}]})
    doc = evaluate_navqa([questions], [r0], ScoringSettings.for_protocol("daaam"),
                         annotations_path=shared_data(OC_CSV))
    a = doc["metrics"]["ALL"]
    assert doc["inputs"]["predictions"][0]["seed"] == "0"
    assert a["num_failed"] == 1 and a["binary_accuracy"] == 1.0 and a["num_binary_accuracy"] == 1
    assert a["spatial_error"] == pytest.approx(2.0)


# -- remembr protocol (REFERENCE 2.5) ----------------------------------------------------------

def test_remembr_protocol_by_hand(tmp_path):
    questions = subset_file(tmp_path, SUBSET)
    preds = write(tmp_path, "p.json", {
        L_TIME: 5.0,                           # minutes ago → |4.04 - 5.0| = 0.96
        L_DUR: 2.5,                            # minutes → 0.2
        L_POS: shifted(JSON_POS, [0, 3, 4]),   # no --annotations: the JSON's GT → 5 m
        L_BIN: "No",                           # "no" == answers.text[1] → correct
        M_TEXT: "blue",                        # skipped ("Skipping text questions for now")
        # M_TIME missing → no time_error key
        S_YES: {"binary": "maybe"},            # AgentOutput field not yes/no → no key ("invalid"), counts as wrong
        # S_YES2 missing → no key, counts as wrong
        S_TIME: "1.5",                         # a numeric string (ReMEmbR evals it) → |1.08 - 1.5| = 0.42
    })
    doc = evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("remembr"))
    assert doc["answer_type_given"] is False
    a = doc["metrics"]["ALL"]
    assert a["binary_accuracy"] == pytest.approx(1 / 3) and a["num_binary"] == 3 and a["num_binary_accuracy"] == 3
    assert a["spatial_error"] == pytest.approx(5.0)
    assert a["temporal_error"] == pytest.approx((0.96 + 0.2 + 0.42) / 3) and a["num_temporal_error"] == 3
    assert a["num_missing"] == 2 and a["num_invalid"] == 1 and a["num_text_unjudged"] == 1
    assert doc["metrics"]["MEDIUM"]["temporal_error"] is None  # the only MEDIUM time answer is missing
    assert doc["metrics"]["SHORT"]["binary_accuracy"] == 0.0


def test_remembr_agent_output_and_result_file(tmp_path):
    questions = subset_file(tmp_path, [L_POS, L_TIME, L_BIN, M_TEXT])
    agent_output = {"type": "position", "text": "by the bench", "binary": None,
                    "position": str(shifted(JSON_POS, [3, 0, 4])), "orientation": None, "duration": None, "time": None}
    # ReMEmbR's out/<seq>/<qa>/<model>.json: {} for skipped text, the AgentOutput under "response"
    result = write(tmp_path, "remembr+llama3__captions_0.json", {"version": 0.1, "responses": [
        {"id": L_POS, "response": agent_output},
        {"id": L_TIME, "response": {**agent_output, "type": "time", "position": None, "time": 3.04}},  # 1.0
        {"id": L_BIN, "response": {**agent_output, "type": "binary", "binary": "yes"}},               # wrong
        {}]})
    doc = evaluate_navqa([questions], [result], ScoringSettings.for_protocol("remembr"))
    a = doc["metrics"]["ALL"]
    assert a["spatial_error"] == pytest.approx(5.0)
    assert a["temporal_error"] == pytest.approx(1.0)
    assert a["binary_accuracy"] == 0.0 and a["num_missing"] == 0


def test_remembr_on_navqa_skeletons_with_data_csv(tmp_path):
    """NaVQA ships qa_unfilled.json skeletons; data.csv fills binary/text/duration. ReMEmbR's
    position (robot pose) and time (caption time) ground truth need CODa, so they have none here."""
    skeleton = shared_data("navqa/0/qa_unfilled.json")
    preds = write(tmp_path, "p.json", {L_BIN: "no", S_YES: "no", L_DUR: 2.5})
    doc = evaluate_navqa([skeleton], [preds], ScoringSettings.for_protocol("remembr"),
                         annotations_path=shared_data("navqa/data.csv"))
    a = doc["metrics"]["ALL"]
    # sequence 0: 4 binary (1 right, 1 wrong, 2 missing), 2 duration, 12 position, 7 time, 5 text
    assert (a["num_binary"], a["num_duration"], a["num_position"], a["num_time"], a["num_text"]) == (4, 2, 12, 7, 5)
    assert a["binary_accuracy"] == pytest.approx(1 / 4)
    assert a["temporal_error"] == pytest.approx(0.2) and a["num_temporal_error"] == 1
    assert a["num_no_ground_truth"] == 19 and a["spatial_error"] is None
    with pytest.raises(InputError, match=r"qa_unfilled.json skeleton\); pass the answers with --annotations"):
        evaluate_navqa([skeleton], [preds], ScoringSettings.for_protocol("remembr"))


# -- pooling, buckets, real-file loading -------------------------------------------------------

def test_pooling_is_sample_level_over_seeds(tmp_path):
    questions = subset_file(tmp_path, [L_POS, L_POS2, L_BIN])
    seed0 = write(tmp_path, "s0.json", {"seed": 0, "answers": {
        L_POS: shifted(CSV_POS, [3, 4, 0]),                                  # 5
        L_POS2: shifted([-67.114525, 95.044365, -0.68439513], [0, 3, 4]),    # 5
        L_BIN: "no"}})                                                        # right
    seed1 = write(tmp_path, "s1.json", {"seed": 1, "answers": {
        L_POS: [1.0, 2.0],                                                    # inf: left out
        L_POS2: shifted([-67.114525, 95.044365, -0.68439513], [1, 0, 0]),    # 1
        L_BIN: "yes"}})                                                       # wrong
    doc = evaluate_navqa([questions], [seed0, seed1], ScoringSettings.for_protocol("daaam"),
                         annotations_path=shared_data(OC_CSV))
    a = doc["metrics"]["ALL"]
    assert doc["num_seeds"] == 2 and a["num_questions"] == 6
    assert a["spatial_error"] == pytest.approx((5 + 5 + 1) / 3)  # not the mean of seed means (5 + 1) / 2
    assert a["num_spatial_error"] == 3 and a["binary_accuracy"] == 0.5 and a["num_binary_accuracy"] == 2


def test_full_sequence_bucket_when_the_id_has_no_length(tmp_path):
    doc = json.loads(shared_data(OC_SEQ0).read_text())
    item = next(i for i in doc["data"] if i["id"] == L_BIN)
    renamed = {**item, "id": "0_" + L_BIN.split("_", 1)[1]}  # length_category stays FULL_SEQUENCE
    questions = write(tmp_path, "q.json", {"version": 0.1, "data": [item, renamed]})
    preds = write(tmp_path, "p.json", {L_BIN: "no", renamed["id"]: "yes"})
    m = evaluate_navqa([questions], [preds], ScoringSettings.for_protocol("daaam"))["metrics"]
    assert m["LONG"]["binary_accuracy"] == 1.0 and m["FULL_SEQUENCE"]["binary_accuracy"] == 0.0
    assert m["ALL"]["binary_accuracy"] == 0.5 and m["SHORT"]["num_questions"] == 0


def test_real_oc_navqa_folder_with_corrected_csv():
    folder = shared_data("oc_navqa/questions")
    annotations = load_annotations(shared_data(OC_CSV))
    questions = load_questions([folder], annotations, OC_CSV)
    by_type: dict[str, int] = {}
    for q in questions:
        by_type[q.type] = by_type.get(q.type, 0) + 1
    # MANIFEST: 209 items (16_MEDIUM_6135dc24 has no JSON entry), types as in the CSV minus one text
    assert len(questions) == 209
    assert by_type == {"binary": 67, "position": 71, "text": 32, "time": 30, "duration": 9}
    q = next(q for q in questions if q.id == L_POS)
    assert q.answers["position"] == CSV_POS  # REFERENCE 2.7b: the CSV's GT Response wins
    assert q.question.startswith("The current time is 656.96 seconds from start")
    assert q.question.endswith("\n Where is the closest place to sit?")
    assert {q.bucket for q in questions} == {"LONG", "MEDIUM", "SHORT"}


def test_real_oc_navqa_all_unanswered_scores_defaults(tmp_path):
    """Every real time question's prefix parses; nothing answered → daaam's substitutes."""
    preds = write(tmp_path, "empty.json", {})
    doc = evaluate_navqa([shared_data("oc_navqa/questions")], [preds], ScoringSettings.for_protocol("daaam"),
                         annotations_path=shared_data(OC_CSV))
    a = doc["metrics"]["ALL"]
    assert a["num_missing"] == 209 - 32 and a["num_temporal_error"] == 39 and a["num_spatial_error"] == 71
    assert a["binary_accuracy"] == 0.0
    doc = evaluate_navqa([shared_data("oc_navqa/questions")], [preds], ScoringSettings.for_protocol("remembr"))
    a = doc["metrics"]["ALL"]
    assert a["num_temporal_error"] == 0 and a["spatial_error"] is None and a["binary_accuracy"] == 0.0


# -- CLI ---------------------------------------------------------------------------------------

def test_cli_json_and_out(daaam, tmp_path):
    questions = subset_file(tmp_path, [L_BIN, S_YES, L_DUR])
    preds = write(tmp_path, "p.json", {L_BIN: "no", S_YES: "yes", L_DUR: 138})  # 2.3 min → 0 error
    out_file = tmp_path / "metrics" / "navqa.json"
    rc, out, err = daaam("eval", "navqa", "--questions", questions, "--predictions", preds, "--protocol", "daaam",
                         "--annotations", shared_data(OC_CSV), "--no-temporal-filtering", "--json", "--out", out_file)
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["format"] == "daaam.eval.navqa" and doc["temporal_filtering"] is False
    assert doc["metrics"]["ALL"]["binary_accuracy"] == 1.0
    assert doc["metrics"]["ALL"]["temporal_error"] == pytest.approx(0.0)
    assert json.loads(out_file.read_text()) == doc


def test_cli_table(daaam, tmp_path):
    questions = subset_file(tmp_path, [L_BIN, S_YES])
    preds = write(tmp_path, "p.json", {L_BIN: "no"})
    rc, out, err = daaam("eval", "navqa", "--questions", questions, "--predictions", preds, "--protocol", "remembr")
    assert rc == 0, err
    assert "ALL" in out and "SHORT" in out and "0.500" in out


@pytest.mark.parametrize("protocol,answers,expected", [
    ("daaam", "{not json", "is not valid JSON"),
    ("daaam", {"LONG_5a6cef0c-175d-4779-bfd4-f7b193fb9039x": 1.0},
     "entry 'LONG_5a6cef0c-175d-4779-bfd4-f7b193fb9039x' is not a question of the given question files"),
    ("remembr", {L_POS: [1.0, 2.0]}, f"entry '{L_POS}': position answer has 2 values"),
    ("daaam", {L_TIME: "soon"}, f"entry '{L_TIME}': time answer (seconds from start) must be a number"),
    ("daaam", {L_BIN: {"reasoning": "x"}}, f"entry '{L_BIN}': answer object has keys"),
    ("daaam", ["not", "a", "mapping"], "must hold a JSON object"),
])
def test_cli_bad_predictions(daaam, tmp_path, protocol, answers, expected):
    questions = subset_file(tmp_path, [L_TIME, L_POS, L_BIN])
    preds = tmp_path / "bad.json"
    preds.write_text(answers if isinstance(answers, str) else json.dumps(answers))
    rc, out, err = daaam("eval", "navqa", "--questions", questions, "--predictions", preds, "--protocol", protocol)
    assert rc == 2
    assert expected in err and str(preds) in err.replace("\n", "")
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 3  # one line (rich may wrap)


@pytest.mark.parametrize("mutate,expected", [
    (lambda d: d["data"][0].pop("type"), f"entry '{L_TIME}' has no 'type'"),
    (lambda d: d["data"][0].update(type="count"), "has type 'count'"),
    (lambda d: d["data"][1]["answers"].update(position=[1.0, 2.0]), f"entry '{L_POS}': answers.position has 2 values"),
    (lambda d: d["data"][0].update(question="When did you leave the building?"), "seconds from start' prefix"),
    (lambda d: d.pop("data"), "is not in the NaVQA layout"),
])
def test_cli_bad_questions(daaam, tmp_path, mutate, expected):
    path = subset_file(tmp_path, [L_TIME, L_POS])
    doc = json.loads(path.read_text())
    mutate(doc)
    path.write_text(json.dumps(doc))
    preds = write(tmp_path, "p.json", {L_TIME: 1.0, L_POS: [0.0, 0.0, 0.0]})
    rc, out, err = daaam("eval", "navqa", "--questions", path, "--predictions", preds, "--protocol", "daaam")
    assert rc == 2
    flat = err.replace("\n", "")
    assert expected in flat and str(path) in flat and "Traceback" not in err


def test_cli_unknown_protocol(daaam, tmp_path):
    questions = subset_file(tmp_path, [L_BIN])
    preds = write(tmp_path, "p.json", {})
    rc, out, err = daaam("eval", "navqa", "--questions", questions, "--predictions", preds, "--protocol", "nvidia")
    assert rc == 2 and "expected one of remembr, daaam" in err
