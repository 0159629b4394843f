"""What the agent says, loaded from `prompts/dialogue.toml` (data, not code).

Why a check on loading: a prompt is filled with `str.format` fields, and a typo in the TOML
("{segmnet}") would otherwise surface as a KeyError in the middle of a teaching session. The
loader knows every key the manager says and the fields each one is given (`FIELDS`), and
refuses a file that lacks a key or asks for a field it will not get, naming the file and key.
A prompt given as a list is said in turn, one variant after the other, so the agent does not
repeat itself word for word in a long session (deterministic, so tests and logs are stable).
"""

from __future__ import annotations

import string
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ites_agent.config import PathSettings
from ites_agent.errors import ConfigError
from ites_agent.taskmodel import TASKS

#: Every key the manager says, with the fields it fills in.
FIELDS: dict[str, frozenset[str]] = {
    key: frozenset(fields.split())
    for key, fields in {
        "intro_batch": "n video",
        "intro_review": "n name",
        "working_stage1": "",
        "working_stage2": "",
        "busy": "",
        "readback_segment": "n start end text",
        "readback_segment_silent": "n start end",
        "tasks_heard": "steps",
        "step_item": "n text task",
        "step_item_silent": "n task",
        "q_ignore": "n reason start end",
        "q_merge": "n m text",
        "q_split": "n text",
        "q_task_unknown": "n text",
        "q_task_unsure": "n text task confidence",
        "q_task_which": "n",
        "q_task_none": "n text",
        "q_word": "n word text",
        "q_word_which": "n word",
        "q_same_word": "word new segments",
        "q_warning": "warning",
        "q_save": "k steps",
        "q_save_again": "k",
        "q_what_change": "",
        "done_ignore": "n",
        "done_keep": "n",
        "done_merge": "a b text",
        "done_split": "n m",
        "done_correct": "n text",
        "done_same_word": "word new segments",
        "done_set_task": "n task",
        "done_dismiss": "n",
        "done_ack": "",
        "done_undo": "what",
        "nothing_to_undo": "",
        "not_understood": "text",
        "not_understood_silence": "",
        "confirm_heard": "what",
        "confirm_again": "what",
        "confirm_cancelled": "",
        "no_such_segment": "n count",
        "need_segment": "example",
        "need_task": "n",
        "need_correction": "n",
        "edit_failed": "reason",
        "redo_recorded": "n",
        "help": "",
        "saved": "k path",
        "save_failed": "error",
        "job_failed": "error",
        "warning_note": "warning",
        "intro_live": "",
        "prompt_first_step": "",
        "prompt_step": "",
        "got_instruction": "text",
        "got_instruction_earlier": "text",
        "readback_step": "n text",
        "readback_task": "n task",
        "redo_live": "",
        "live_finished": "",
    }.items()
}


def default_file(prompts_dir: str | Path | None = None) -> Path:
    """dialogue.toml of `prompts_dir` (`paths.prompts_dir` of the settings; None: the
    bundled prompts/ folder)."""
    return Path(prompts_dir or PathSettings().prompts_dir) / "dialogue.toml"


def _fields_of(template: str) -> set[str]:
    return {name for _, name, _, _ in string.Formatter().parse(template) if name}


@dataclass
class Prompts:
    """The agent's utterances by key, the spoken task names and the phrases it listens for."""

    say_table: dict[str, list[str]]
    names: dict[str, str] = field(default_factory=dict)
    finish_phrases: tuple[str, ...] = ()
    _turn: dict[str, int] = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, path: str | Path | None = None) -> Prompts:
        """Read and check a prompts file; a problem is a one-line ConfigError naming it."""
        path = Path(path) if path is not None else default_file()
        try:
            raw = tomllib.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"{path}: prompts file not found") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{path}: not valid TOML ({exc})") from None
        table = raw.get("say")
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: no [say] table")
        say: dict[str, list[str]] = {}
        for key, allowed in FIELDS.items():
            value = table.get(key)
            variants = [value] if isinstance(value, str) else value
            if not variants or not all(isinstance(v, str) and v.strip() for v in variants):
                raise ConfigError(f"{path}: [say] {key} is missing or empty")
            for variant in variants:
                try:
                    unknown = _fields_of(variant) - allowed
                except ValueError as exc:
                    raise ConfigError(f"{path}: [say] {key}: bad braces ({exc})") from None
                if unknown:
                    raise ConfigError(
                        f"{path}: [say] {key} uses {{{sorted(unknown)[0]}}}, which it is not given"
                        f" (it may use: {', '.join(sorted(allowed)) or 'no fields'})"
                    )
            say[key] = list(variants)
        listen = raw.get("listen", {})
        names = {str(k): str(v) for k, v in raw.get("names", {}).items()}
        return cls(
            say_table=say,
            names=names,
            finish_phrases=tuple(p.lower() for p in listen.get("finish", ())),
        )

    def say(self, key: str, **fields: object) -> str:
        """The prompt `key` filled with `fields` (variants in turn)."""
        variants = self.say_table[key]
        turn = self._turn.get(key, 0)
        self._turn[key] = turn + 1
        return variants[turn % len(variants)].format(**fields)

    def task_name(self, label: str | None) -> str:
        """How a task label is spoken: "grasping", "rotating a hinge to open", "unknown"."""
        if label is None:
            return self.names.get("UNKNOWN", "unknown")
        if label in self.names:
            return self.names[label]
        return TASKS[label].name if label in TASKS else label
