"""Language: what an instruction asks for, what it is about, and what a reply means.

- `tasks`: the task recognizer (MiniLM embeddings + word features -> 14 tasks, NONE, UNKNOWN).
- `sequence`: grasp-manipulation-release sense over a demonstration's steps.
- `objects`: object name and attribute (spaCy), pronouns resolved to the last named object.
- `intents`: reply intents for the dialogue, numbered commands included.
- `embedding`: the offline MiniLM sentence encoder they share (ONNX Runtime; `encoder_export`
  makes its ONNX file from the torch model at set-up).

Importing this package loads no model: onnxruntime and spaCy are imported on first use, and a
recognition never imports torch or transformers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from ites_agent.language.intents import Intent, parse_intent
    from ites_agent.language.objects import extract_object
    from ites_agent.language.sequence import SequenceResult, SequenceWarning, recognize_sequence
    from ites_agent.language.tasks import Recognition, TaskRecognizer, TrainReport, train

_EXPORTS = {
    "Intent": "intents",
    "parse_intent": "intents",
    "extract_object": "objects",
    "SequenceResult": "sequence",
    "SequenceWarning": "sequence",
    "recognize_sequence": "sequence",
    "Recognition": "tasks",
    "TaskRecognizer": "tasks",
    "TrainReport": "tasks",
    "train": "tasks",
}

__all__ = [
    "Intent",
    "Recognition",
    "SequenceResult",
    "SequenceWarning",
    "TaskRecognizer",
    "TrainReport",
    "extract_object",
    "parse_intent",
    "recognize_sequence",
    "train",
]


def __getattr__(name: str) -> Any:
    """Import the submodule that defines `name` on first access (keeps `import` cheap)."""
    if name in _EXPORTS:
        module = importlib.import_module(f"ites_agent.language.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(name)
