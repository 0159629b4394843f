"""Property-based tests: whatever a user says or a disk holds, nothing raises and nothing is lost.

- the reply parser takes any text (unicode, control characters, very long) and returns an
  intent the dialogue knows;
- the session loader, given session.json truncated, with bytes changed, with a field of the
  wrong kind or another schema version, either loads it or refuses in one line naming the
  file, and never writes to it;
- the task-model writer, given any values a daemon might produce (NaN and infinities
  included), writes strict JSON that validates against the schema, or refuses in one line and
  writes nothing.

Example counts are fixed (`derandomize`) so a run is deterministic and fast; `ITES_FUZZ_EXAMPLES`
raises them for a longer hunt (benchmarks/faults.py reads the same settings).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import jsonschema
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ites_agent import taskmodel as tm
from ites_agent.errors import ItesError, SessionError, TaskModelError
from ites_agent.language.intents import INTENTS, parse_intent
from ites_agent.session import SESSION_FILE, Inputs, SegmentRecord, Session

EXAMPLES = int(os.environ.get("ITES_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# -- the reply parser ---------------------------------------------------------------------------

WORDS = ["yes", "no", "merge", "ignore", "segment", "two", "3", "and", "undo", "redo", "it",
         "says", "grasp", "the", "cup", "step", "is", "split", "keep", "save", "help", "again",
         "uh", "wait", "one", "seventeen", "-1", "999999999999", "0"]
replies = st.one_of(
    st.text(),
    st.text(st.characters(codec="utf-8"), min_size=1, max_size=60),
    st.text(st.characters(categories=["Cc", "Cf", "Zs", "Zl", "Zp"]), max_size=40),
    st.lists(st.sampled_from(WORDS), max_size=12).map(" ".join),
    st.builds(lambda w, junk: f"{' '.join(w)}{junk}", st.lists(st.sampled_from(WORDS), max_size=6),
              st.text(max_size=10)),
    st.text(min_size=2000, max_size=20000),
)
KNOWN_INTENTS = set(INTENTS) | {"UNKNOWN"}


@FUZZ
@given(replies)
def test_the_reply_parser_takes_any_text(text):
    got = parse_intent(text)
    assert got.intent in KNOWN_INTENTS
    for slot in ("segment", "segment2"):
        value = getattr(got, slot, None)
        assert value is None or (isinstance(value, int) and value >= 0)
    confidence = getattr(got, "confidence", None)
    assert confidence is None or 0.0 <= confidence <= 1.0
    json.dumps(got.to_dict())  # what `ites intent --json` prints


# -- the session loader -------------------------------------------------------------------------


def saved_session_bytes() -> bytes:
    with tempfile.TemporaryDirectory() as d:
        s = Session.create(Path(d) / "s", Inputs(video="/x/place.webm"))
        s.state.fps, s.state.n_frames, s.state.frame_size = 30.0, 60, (640, 360)
        s.state.segments = [SegmentRecord(index=i + 1, start_frame=30 * i, end_frame=30 * i + 29,
                                          start_s=float(i), end_s=i + 0.97,
                                          transcript="Grasp the cup.") for i in range(2)]
        s.record_decision("ignore", segment=1)
        s.state.segments[0].state = "ignored"
        s.save()
        return (Path(d) / "s" / SESSION_FILE).read_bytes()


GOOD = saved_session_bytes()
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=12,
)


def _paths(obj, prefix=()):
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, (*prefix, i))


GOOD_PATHS = [p for p in _paths(json.loads(GOOD)) if p]


def _replaced(path, value) -> bytes:
    data = json.loads(GOOD)
    at = data
    for key in path[:-1]:
        at = at[key]
    at[path[-1]] = value
    return json.dumps(data).encode()


damaged = st.one_of(
    st.integers(0, len(GOOD) - 1).map(lambda n: GOOD[:n]),  # truncated
    st.lists(st.tuples(st.integers(0, len(GOOD) - 1), st.integers(0, 255)), min_size=1,
             max_size=8).map(lambda flips: bytes(
                 b if i not in dict(flips) else dict(flips)[i] for i, b in enumerate(GOOD))),
    st.tuples(st.sampled_from(GOOD_PATHS), JSON_VALUES).map(lambda pv: _replaced(*pv)),
    JSON_VALUES.filter(lambda v: v != 1).map(lambda v: _replaced(("schema_version",), v)),
    st.binary(max_size=300),
    st.integers(1, 50_000).map(lambda depth: b"[" * depth + b"]" * depth),
)


@FUZZ
@given(damaged)
def test_the_session_loader_refuses_damage_in_one_line_and_never_writes(data):
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "s"
        root.mkdir()
        (root / SESSION_FILE).write_bytes(data)
        try:
            session = Session.open(root)
        except SessionError as exc:
            message = str(exc)
            assert "\n" not in message and len(message) < 400
            assert message.startswith(str(root))
        else:
            assert session.state.schema_version == 1
        assert (root / SESSION_FILE).read_bytes() == data
        assert sorted(p.name for p in root.iterdir()) == [SESSION_FILE]


# -- the task-model writer ----------------------------------------------------------------------

numbers = st.one_of(st.floats(), st.integers(-10**6, 10**6))
vectors = st.lists(numbers, min_size=3, max_size=3)
BY_TYPE = {
    "string": st.text(max_size=30),
    "float": numbers,
    "vector": vectors,
    "vector list": st.lists(vectors, max_size=5),
    "labanotation": st.dictionaries(st.sampled_from(tm.LABAN_SEGMENTS),
                                    st.none() | st.sampled_from(tm.LABAN_DIRECTIONS)),
    "object": JSON_VALUES | st.dictionaries(st.text(max_size=5), numbers, max_size=3),
}


@st.composite
def task_models(draw) -> tm.TaskModel:
    tasks = []
    for label in draw(st.lists(st.sampled_from(sorted(tm.TASKS)), max_size=3)):
        start = draw(st.integers(0, 10_000))
        end = start + draw(st.integers(0, 500))
        task = tm.new_task(label, segment=tm.SegmentRef(
            start_frame=start, end_frame=end, start_s=start / 30, end_s=end / 30),
            verbal_input=draw(st.text(max_size=40)),
            recognition={"confidence": draw(numbers), "engine": "minilm"})
        for param in task.parameters.values():
            if draw(st.booleans()):
                param.value = draw(st.none() | BY_TYPE[param.type])
                param.filled_by_daemon = param.value is not None
                param.source = draw(st.sampled_from(tm.SOURCES))
                if draw(st.integers(0, 9)) == 0:  # a daemon naming a frame the schema lacks
                    param.coordinate_system = draw(st.sampled_from(tm.COORDINATE_SYSTEMS)
                                                   | st.text(max_size=6))
                param.reason = None if param.value is not None else draw(st.text(max_size=20))
        tasks.append(task)
    return tm.TaskModel(rawdata_path=draw(st.text(max_size=20)), tasks=tasks)


SCHEMA = json.loads((Path(tm.__file__).parent / "taskmodel.schema.json").read_text())
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)  # built once: checking the schema is slow


def _finite(obj) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, list):
        return all(_finite(v) for v in obj)
    return True


def _writable(model: tm.TaskModel) -> bool:
    """Whether the model's JSON is finite and follows the schema (the writer must accept it)."""
    data = model.to_json()
    if not _finite(data):
        return False
    return VALIDATOR.is_valid(json.loads(json.dumps(data)))


@settings(FUZZ, max_examples=max(20, EXAMPLES // 3))  # a schema check costs ~50 ms a model
@given(task_models())
def test_the_task_model_writer_emits_schema_valid_strict_json(model):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "taskmodel.json"
        try:
            model.write(out)
        except TaskModelError as exc:
            assert "\n" not in str(exc) and str(exc).startswith("task ")
            assert not out.exists()
            assert not _writable(model), f"a valid model refused: {exc}"
            return
        except ItesError as exc:  # pragma: no cover - a write failure would be a bug here
            raise AssertionError(exc) from None
        text = out.read_text(encoding="utf-8")
        data = json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(
            AssertionError(f"not strict JSON: {c}")))
        VALIDATOR.validate(data)
        assert tm.read(out).dumps() == text  # read back and written again: the same bytes
