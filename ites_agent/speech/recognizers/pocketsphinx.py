"""pocketsphinx with a JSGF grammar of the short replies the agent listens for.

Why a grammar: pocketsphinx's free decoding with its bundled en-us language model is poor, but
constrained to a few dozen command phrases it is accurate and needs a fraction of whisper's
time and memory. It can only answer with a phrase of the grammar, so it suits yes/no/merge
replies and nothing else; `benchmarks/speech.py` measures whether it beats whisper on them
before `asr.command_engine = "pocketsphinx"` is worth choosing.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ites_agent.errors import EngineUnavailable, ModelFileError
from ites_agent.speech.recognizers.base import ASR_RATE, Transcript, empty_transcript, to_asr_rate

NUMBERS = (
    "one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen "
    "sixteen seventeen eighteen nineteen twenty"
).split()
TASK_WORDS = (
    "grasping",
    "releasing",
    "picking",
    "picking up",
    "bringing",
    "placing",
    "opening",
    "closing",
    "wiping",
    "peeling",
    "pouring",
    "holding",
    "cutting",
)

_FILLERS = {"<s>", "</s>", "<sil>", "[NOISE]", "NULL"}

#: What the review dialogue's help teaches, as JSGF rules over `<number>` and `<task>`.
_COMMANDS = """yes | no | yeah | okay | correct | right | wrong
  | that's right | that's wrong | yes please | no thanks
  | ignore [it] | ignore [<unit>] <number> | leave it out | keep it | keep [<unit>] <number>
  | merge [them] | merge [<unit>] <number> and <number> | merge with the (previous | next) one
  | split [<unit>] <number> | keep it as one step
  | undo | help | redo | again | do it again | that's all | save | repeat | repeat that
  | say again | stop | next
  | [<unit>] <number> is <task>"""


def command_grammar(segments: int | None = None, tasks: Sequence[str] = TASK_WORDS,
                    expect_task: bool = False) -> str:
    """The command grammar for one question: segment numbers 1..`segments` only (all of
    `NUMBERS` when unknown), the task names `tasks`; with `expect_task` a task name alone is
    an answer too ("which task is it?" "grasping")."""
    n = len(NUMBERS) if not segments else max(1, min(int(segments), len(NUMBERS)))
    names = [t.lower() for t in tasks if t.strip()] or list(TASK_WORDS)
    commands = _COMMANDS + (" | <task>" if expect_task else "")
    return (f"#JSGF V1.0;\ngrammar commands;\n<number> = {' | '.join(NUMBERS[:n])};\n"
            f"<task> = {' | '.join(dict.fromkeys(names))};\n<unit> = segment | step;\n"
            f"public <command> = {commands};\n")


#: The replies of the review dialogue (prompts/dialogue.toml's help text) as a JSGF grammar.
COMMAND_GRAMMAR = command_grammar()


def model_files() -> tuple[Path, Path]:
    """The acoustic model folder and pronouncing dictionary shipped with pocketsphinx."""
    try:
        import pocketsphinx  # deferred: an optional engine, loaded only when configured
    except ImportError:
        raise EngineUnavailable(
            "pocketsphinx is not installed (pip install pocketsphinx==5.1.1)"
        ) from None
    root = Path(pocketsphinx.get_model_path())
    hmm, dic = root / "en-us" / "en-us", root / "en-us" / "cmudict-en-us.dict"
    for path in (hmm, dic):
        if not path.exists():
            raise ModelFileError(f"{path}: pocketsphinx model file missing; reinstall pocketsphinx")
    return hmm, dic


class PocketSphinxRecognizer:
    """Decodes one utterance against a JSGF grammar (the command grammar by default).

    `use_grammar(text)` switches to another grammar (the dialogue's context for the next
    question); each grammar is compiled once and kept (a few ms to switch back to it).
    """

    name = "pocketsphinx"

    def __init__(self, grammar: str = COMMAND_GRAMMAR) -> None:
        from pocketsphinx import Decoder  # deferred: see model_files

        hmm, dic = model_files()
        self._searches: dict[str, str] = {}
        self.alternatives: tuple[tuple[str, float], ...] = ()
        """The last utterance's n-best phrases (text, score relative to the best: 1 = as
        likely), best first."""
        try:
            self._decoder = Decoder(hmm=str(hmm), dict=str(dic), loglevel="FATAL")
        except (RuntimeError, ValueError) as exc:
            raise EngineUnavailable(f"pocketsphinx: cannot load its model ({exc})") from None
        self._lock = threading.Lock()  # one decoder, one utterance at a time
        self.use_grammar(grammar)

    def knows(self, word: str) -> bool:
        """Whether the pronouncing dictionary holds `word` (a grammar may use only these)."""
        return self._decoder.lookup_word(word.lower()) is not None

    def use_grammar(self, grammar: str) -> None:
        """Decode the next utterances against `grammar` (JSGF text)."""
        with self._lock:
            name = self._searches.get(grammar)
            if name is None:
                name = f"g{len(self._searches)}"
                try:
                    self._decoder.add_jsgf_string(name, grammar)
                except (RuntimeError, ValueError) as exc:
                    raise EngineUnavailable(
                        f"pocketsphinx: cannot load the grammar ({exc})") from None
                self._searches[grammar] = name
            self._decoder.activate_search(name)

    def transcribe(
        self, samples: np.ndarray, sample_rate: int, *, hints: Sequence[str] = ()
    ) -> Transcript:
        """`hints` are ignored: the grammar is the vocabulary."""
        x = to_asr_rate(samples, sample_rate)
        duration = len(x) / ASR_RATE
        pcm = (np.clip(x, -1.0, 1.0) * 32767).astype("<i2").tobytes()
        with self._lock:
            d = self._decoder
            d.start_utt()
            d.process_raw(pcm, full_utt=True)
            d.end_utt()
            hyp = d.hyp()
            if hyp is None or not hyp.hypstr.strip():
                self.alternatives = ()
                return empty_transcript(self.name, duration)
            frames = [(s.start_frame, s.end_frame) for s in d.seg() if s.word not in _FILLERS]
            # The lattice posterior of the best path: low for mumbles, but a grammar engine
            # cannot reject speech outside its grammar (it answers the nearest phrase).
            confidence = float(hyp.prob or 0.0)
            self.alternatives = self._nbest(hyp)
        fps = 100.0  # pocketsphinx frames are 10 ms
        start = frames[0][0] / fps if frames else 0.0
        end = frames[-1][1] / fps if frames else duration
        return Transcript(
            text=hyp.hypstr.strip(),
            confidence=min(1.0, max(0.0, confidence)),
            start_s=start,
            end_s=min(end, duration),
            engine=self.name,
        )

    def _nbest(self, best, most: int = 4) -> tuple[tuple[str, float], ...]:
        """Other phrases of the lattice, with their likelihood relative to the best one."""
        logmath = self._decoder.get_logmath()
        out: dict[str, float] = {}
        try:
            for i, h in enumerate(self._decoder.nbest()):
                if i >= 20 or len(out) >= most:
                    break
                text = " ".join(h.hypstr.split())
                if text and text not in out:
                    out[text] = float(logmath.exp(h.score - best.best_score))
        except (RuntimeError, AttributeError, TypeError):  # no lattice for this utterance
            pass
        return tuple(out.items()) or ((best.hypstr.strip(), 1.0),)
