"""The offline recognizer: faster-whisper with the bundled faster-whisper-base weights.

How one utterance is decoded, and why:
1. Voice activity (silero) finds the speech; with none there is no decoding at all, because
   whisper given silence and a prompt tends to recite the prompt.
2. Only the speech plus `asr.utterance_pad_s` either side is decoded: a pause of three seconds
   with one second of speech otherwise invites hallucinated tails ("Thank you.").
3. With domain biasing the decoder gets the short teaching prompt (vocabulary.whisper_prompt),
   and the leak guard checks the words against the audio; when it drops a word inside the
   utterance, an unprompted pass of the same clip fills its time span (a hallucinated tail after
   the speech needs no filling). Without biasing one unprompted pass is made.
Decoding is a beam search at temperature 0 only (deterministic, and temperature fallback only
lengthened hallucinations on these short clips), with a token budget proportional to the clip's
length. The model is loaded once per process and folder (`WhisperRecognizer.shared`).

The encoder window: faster-whisper pads every clip to whisper's 30 s, but a clip shorter than
`WINDOW_S` is encoded in a window of that length instead. The encoder's cost grows faster than
its window (2 cores, int8, quiet: 0.40 s for 30 s, 0.15 s for 20 s) and CTranslate2 encodes a
shorter one as well; on the 21 real instructions, 42 spoken corrections and 56 commands the 20 s
window heard as well as 30 s, except one verb flip on a real instruction that the pipeline's
rehearing corrects (`benchmarks/speech.py`, `benchmarks/dialogue.py`). Windows of 5-10 s did
not: whisper then repeats itself ("Yes. Yes. Yes."). Such a clip is beam-searched with
CTranslate2 directly (faster-whisper's loop would pad it to 30 s) and its words are timed with
faster-whisper's own alignment; a longer clip goes through faster-whisper's loop.

A reply to the agent's question (`purpose="command"`: "yes", "segment 5 says put down the
spam") is decoded for speed, since the user waits for the answer: one pass without word
timings, so no guard and no unprompted fill pass, in a `REPLY_WINDOW_S` (10 s) window
(`reply_window_s`). Each hypothesis written twice ("Merge two and three. Merge two and
three.", which whisper does in short windows) is read once (`collapse_repeats`). Measured
(session 6, issue 18): the 10 s window read as many of `benchmarks/voice.py`'s 140 replies right
at first (124 against 121 at 20 s, none wrong at confidence >= 0.7) at 484 ms CPU per reply
against 862 ms (both cores, load 8-11); but it changes the n-best of a word or two: piper's
"undo" in tests/test_dialogue_voice.py's script (heard as "And you."; at 20 s "Undo." is the
beam's 4th) lost "Undo." from the 5-best. So a reply with less than `SHORT_REPLY_S` of speech
keeps the 20 s window. 6-8 s windows: 420-450 ms, as many right, more n-best changes.
"""

from __future__ import annotations

import logging
import math
import os
import re
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ites_agent.errors import EngineUnavailable, ModelFileError
from ites_agent.speech import vad
from ites_agent.speech.context import guard_by_utterance
from ites_agent.speech.recognizers.base import (
    ASR_RATE,
    NUMBER_WORDS,
    Transcript,
    Word,
    empty_transcript,
    to_asr_rate,
)
from ites_agent.speech.vocabulary import (
    command_prompt,
    needs_fill,
    normalize,
    whisper_prompt,
    words_text,
)
from ites_agent.speech.weights import whisper_base_dir

if TYPE_CHECKING:
    from ites_agent.config import Settings

log = logging.getLogger(__name__)

# CTranslate2's OpenMP threads spin while they wait for work by default. On two cores that
# starves every other thread that computes at the same time (the voice detector reading the
# microphone, piper, the grammar pass, a warm-up): a first answer after warming the engines
# in the background took 22 s instead of 4.2 s with passive waiting (load 6,
# benchmarks/voice.py --first warm). Set before CTranslate2 loads; a setting made outside
# stays.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

_models: dict[tuple[str, str, int], object] = {}
_models_lock = threading.Lock()

_END_SLACK_S = 0.3
"""How far before the end of voice activity whisper's last word may end and still count as the
end of the speech (word ends come out early, and silero's end comes late, by about 0.1 s)."""

#: The encoder window of a clip shorter than it, in seconds; whisper's own is 30.
WINDOW_S = 20.0
#: The encoder window of a reply (`decode_reply`, `reply_window_s`), in seconds (see the
#: module docstring), and of a reply shorter than `SHORT_REPLY_S` of speech.
REPLY_WINDOW_S = 10.0
SHORT_REPLY_S = 0.8
#: The audio one decoder call of whisper hears (faster-whisper's loop cuts a longer clip into
#: these); its token budget must leave room for the prompt within the model's 448 tokens.
MODEL_WINDOW_S = 30.0
#: Punctuation faster-whisper joins to the word before (or after) it when it times words.
_PREPEND = "\"'“¿([{-"
_APPEND = "\"'.。,，!！?？:：”)]}、"
#: Mel frames per second of whisper's features.
_FRAMES_PER_S = 100


def load_model(model_dir: Path, compute_type: str = "int8", threads: int = 2):
    """The faster-whisper model of `model_dir`, loaded once per process (never from a hub)."""
    key = (str(model_dir), compute_type, int(threads))
    with _models_lock:
        if key not in _models:
            os.environ.setdefault("HF_HUB_OFFLINE", "1")
            try:
                # deferred: faster-whisper loads CTranslate2 (1-2 s), and only after
                # OMP_WAIT_POLICY is set (module top); a process that never hears skips it
                from faster_whisper import WhisperModel
            except ImportError:
                raise EngineUnavailable(
                    "faster-whisper is not installed (pip install faster-whisper==1.2.1)"
                ) from None
            if not (Path(model_dir) / "model.bin").is_file():
                raise ModelFileError(f"{model_dir}: no model.bin here; not a whisper model folder")
            try:
                _models[key] = WhisperModel(
                    str(model_dir),
                    device="cpu",
                    compute_type=compute_type,
                    cpu_threads=int(threads),
                    local_files_only=True,
                )
            except (RuntimeError, ValueError, OSError) as exc:
                raise ModelFileError(f"{model_dir}: whisper cannot load it ({exc})") from None
            # deferred with faster-whisper (above): a long recording's features a minute at a
            # time, so hearing it whole does not hold its whole transform (whisper_features.py)
            from ites_agent.speech.recognizers.whisper_features import use_windowed_features

            use_windowed_features(_models[key])
        return _models[key]


@dataclass
class Decoding:
    """One pass of the decoder over a clip: its words (clip time) and mean log-probability."""

    words: list[Word]
    avg_logprob: float
    no_speech_prob: float
    alternatives: tuple[tuple[str, float], ...] = ()
    """A reply's n-best hypotheses, best first: (text, mean log-probability per token)."""


@dataclass
class WhisperDetails:
    """What the last `transcribe` did, for benchmarks and logs."""

    prompt: str | None
    prompted_text: str | None
    unprompted_text: str | None
    dropped: list[tuple[str, str]]
    passes: int
    alternatives: tuple[tuple[str, float], ...] = ()
    """A reply's n-best hypotheses (text, confidence), best first (`purpose="command"`)."""


class WhisperRecognizer:
    """faster-whisper-base on the CPU, with the teaching vocabulary as prompt and a leak guard."""

    name = "whisper"

    def __init__(
        self,
        model_dir: Path | None = None,
        *,
        language: str = "en",
        compute_type: str = "int8",
        threads: int = 2,
        beam_size: int = 5,
        biasing: bool = True,
        guard: bool = True,
        pad_s: float = 0.3,
        cache_dir: Path | None = None,
        purpose: str = "instruction",
        prompt_fn: Callable[[Sequence[str]], str] | None = None,
        hypotheses: int = 1,
    ) -> None:
        if model_dir is None:
            model_dir = whisper_base_dir(cache_dir)
        self.model_dir = Path(model_dir)
        self.model = load_model(self.model_dir, compute_type, threads)
        self.language = language
        self.beam_size = beam_size
        self.biasing = biasing
        self.guard = guard
        self.pad_s = pad_s
        self.purpose = purpose
        self.prompt_fn = prompt_fn
        """Builds the prompt from the hints; None: the teaching (or command) prompt."""
        self.hypotheses = hypotheses
        """A reply's n-best hypotheses to keep (`last.alternatives`), for rescoring in the
        dialogue's context; the beam search makes them anyway, so they cost nothing."""
        self.last: WhisperDetails | None = None

    @classmethod
    def shared(cls, settings: Settings, **overrides) -> WhisperRecognizer:
        """A recognizer configured from the settings; the model itself is shared per process."""
        asr = settings.asr
        options = dict(
            model_dir=asr.whisper_model_dir,
            language=asr.language,
            compute_type=asr.whisper_compute_type,
            threads=asr.whisper_threads,
            beam_size=asr.whisper_beam_size,
            biasing=asr.domain_biasing,
            guard=asr.leak_guard,
            pad_s=asr.utterance_pad_s,
            cache_dir=settings.paths.cache_dir,
        )
        options.update(overrides)
        return cls(**options)

    # -- decoding --------------------------------------------------------------------------

    def decode(
        self,
        clip: np.ndarray,
        prompt: str | None,
        speech_s: float | None = None,
        speech_end_s: float | None = None,
    ) -> Decoding:
        """One pass at temperature 0 over a 16 kHz clip, with word timestamps.

        In a `WINDOW_S` window when the clip fits (see the module's docstring), else through
        faster-whisper's loop (`_decode_long`).
        """
        duration = len(clip) / ASR_RATE
        got = self._search(clip, prompt, duration if speech_s is None else speech_s,
                           timestamps=True)
        if got is None:
            return self._decode_long(clip, prompt, speech_s, speech_end_s)
        result, ids, tokenizer, encoded, frames = got
        if not ids:
            return Decoding([], -math.inf, float(result.no_speech_prob))
        from faster_whisper.transcribe import merge_punctuations  # deferred: see load_model

        alignment = self.model.find_alignment(tokenizer, [ids], encoded, frames)[0]
        merge_punctuations(alignment, _PREPEND, _APPEND)
        words = [Word(w["word"], float(w["start"]), float(w["end"]), float(w["probability"]))
                 for w in alignment if w["word"]]
        return Decoding(words, _avg_logprob(result, ids), float(result.no_speech_prob))

    def decode_reply(self, clip: np.ndarray, prompt: str | None, speech_s: float,
                     hypotheses: int = 1) -> Decoding:
        """One pass over a short reply, without timings: its text as one "word", and with
        `hypotheses` > 1 the beam's n-best texts (for rescoring in the dialogue's context)."""
        got = self._search(clip, prompt, speech_s, timestamps=False, hypotheses=hypotheses,
                           window_s=reply_window_s(speech_s))
        if got is None:  # no short reply: whisper's way
            return self._decode_long(clip, prompt, speech_s)
        result, ids, tokenizer, _encoded, _frames = got
        text = collapse_repeats(tokenizer.decode(ids))
        words = [Word(text, 0.0, len(clip) / ASR_RATE, 1.0)] if text.strip() else []
        alternatives = []
        for seq, score in zip(result.sequences_ids, result.scores, strict=False):
            seq = [t for t in seq if t < tokenizer.eot]
            alternatives.append((collapse_repeats(tokenizer.decode(seq).strip()),
                                 float(score) * len(seq) / (len(seq) + 1)))
        return Decoding(words, _avg_logprob(result, ids), float(result.no_speech_prob),
                        tuple(alternatives))

    def _search(self, clip: np.ndarray, prompt: str | None, speech_s: float, timestamps: bool,
                hypotheses: int = 1, window_s: float = WINDOW_S):
        """Encode a clip in a `WINDOW_S` window and beam-search it, or None when it is longer.

        Returns (CTranslate2 result, text token ids, tokenizer, encoder output, the clip's own
        frames). The decoder settings are `_decode_long`'s (language, beam, temperature 0,
        token budget); tokens with non-Latin characters are suppressed, as the speech here is
        English (in a short window whisper once wrote "five" as "五").
        """
        model = self.model
        features = model.feature_extractor(clip)
        frames = features.shape[1]
        window = max(frames, int(window_s * _FRAMES_PER_S))
        if window > model.feature_extractor.nb_max_frames:
            return None
        features = np.pad(features, ((0, 0), (0, window + window % 2 - frames)))
        tokenizer = _tokenizer(model, self.language)
        previous = tokenizer.encode(" " + prompt.strip()) if prompt else []
        tokens = model.get_prompt(tokenizer, previous, without_timestamps=not timestamps)
        suppress = _suppressed(tokenizer)
        encoded = model.encode(features)
        result = model.model.generate(
            encoded, [tokens], beam_size=self.beam_size,
            max_length=len(tokens) + _token_budget(speech_s), suppress_blank=True,
            suppress_tokens=suppress, return_scores=True, return_no_speech_prob=True,
            num_hypotheses=max(1, min(int(hypotheses), self.beam_size)),
        )[0]
        ids = [t for t in result.sequences_ids[0] if t < tokenizer.eot]  # no timestamps
        return result, ids, tokenizer, encoded, frames

    def _decode_long(
        self,
        clip: np.ndarray,
        prompt: str | None,
        speech_s: float | None = None,
        speech_end_s: float | None = None,
    ) -> Decoding:
        """A clip longer than `WINDOW_S`, through faster-whisper's loop of 30 s windows.

        With `speech_end_s` (where voice activity ends, clip time) decoding stops once the
        words reach it. Why: whisper ends a short utterance without a closing timestamp, and
        faster-whisper then opens a second 30 s window at the last word's end, over the
        trailing pad alone: a second encoder pass, and a beam search that hallucinates ("I'm
        sorry, I'm sorry") until its token budget runs out. That window held nothing to hear
        and cost more than the first one.
        """
        duration = len(clip) / ASR_RATE
        segments, _info = self.model.transcribe(
            clip,
            language=self.language,
            beam_size=self.beam_size,
            temperature=0.0,
            initial_prompt=prompt,
            condition_on_previous_text=False,
            word_timestamps=True,
            vad_filter=False,
            max_new_tokens=_window_token_budget(duration if speech_s is None else speech_s),
        )
        words: list[Word] = []
        logprobs: list[float] = []
        no_speech: list[float] = []
        for seg in segments:
            logprobs.append(seg.avg_logprob)
            no_speech.append(seg.no_speech_prob)
            for w in seg.words or []:
                words.append(Word(w.word, float(w.start), float(w.end), float(w.probability)))
            if speech_end_s is not None and seg.end >= speech_end_s - _END_SLACK_S:
                break  # the speech is covered; the generator's next window is the pad alone
        return Decoding(
            words=words,
            avg_logprob=float(np.mean(logprobs)) if logprobs else -math.inf,
            no_speech_prob=float(np.max(no_speech)) if no_speech else 1.0,
        )

    def transcribe(
        self, samples: np.ndarray, sample_rate: int, *, hints: Sequence[str] = ()
    ) -> Transcript:
        """VAD, crop, prompted pass, guard (and an unprompted pass when it dropped words);
        for a reply (purpose "command"): VAD, crop, one quick pass (`decode_reply`)."""
        x = to_asr_rate(samples, sample_rate)
        duration = len(x) / ASR_RATE
        speech = vad.speech_intervals(x, ASR_RATE) if len(x) else []
        if not speech:
            self.last = WhisperDetails(None, None, None, [], 0)
            return empty_transcript(self.name, duration)
        lo = max(0.0, speech[0][0] - self.pad_s)
        hi = min(duration, speech[-1][1] + self.pad_s)
        clip = x[int(lo * ASR_RATE) : int(hi * ASR_RATE)]
        clip_speech = [(s - lo, e - lo) for s, e in speech]

        make_prompt = self.prompt_fn or (
            command_prompt if self.purpose == "command" else whisper_prompt
        )
        prompt = make_prompt(hints) if self.biasing else None
        speech_s = sum(e - s for s, e in speech)
        speech_end = clip_speech[-1][1]
        reply = self.purpose == "command"
        if reply:
            first = self.decode_reply(clip, prompt, speech_s, hypotheses=self.hypotheses)
        else:
            first = self.decode(clip, prompt, speech_s, speech_end)
        words, dropped = first.words, []
        plain: Decoding | None = None
        passes = 1
        if self.guard and not reply:
            # per utterance: a recording decoded whole repeats real sentences ("Move the juice.")
            result = guard_by_utterance(first.words, clip_speech)
            if prompt is not None and needs_fill(result, len(first.words)):
                plain = self.decode(clip, None, speech_s, speech_end)
                passes = 2
                result = guard_by_utterance(first.words, clip_speech, plain.words)
            words = result.words
            dropped = [(w.text.strip(), why) for w, why in result.dropped]
            if dropped:
                log.info("leak guard dropped %s", dropped)
        self.last = WhisperDetails(
            prompt=prompt,
            prompted_text=words_text(first.words) if prompt else None,
            unprompted_text=words_text(plain.words)
            if plain
            else (None if prompt else words_text(first.words)),
            dropped=dropped,
            passes=passes,
            alternatives=tuple((t, _confidence(lp, first.no_speech_prob))
                               for t, lp in first.alternatives),
        )
        text = words_text(words)
        if not text:
            return empty_transcript(self.name, duration)
        confidence = _confidence(first.avg_logprob, first.no_speech_prob)
        shifted = [Word(w.text.strip(), w.start_s + lo, w.end_s + lo, w.probability) for w in words]
        return Transcript(
            text=text,
            confidence=float(min(1.0, max(0.0, confidence))),
            start_s=shifted[0].start_s,
            end_s=shifted[-1].end_s,
            engine=self.name,
            words=shifted,
        )


_SENTENCE = re.compile(r"[^.!?]+[.!?]*")


def _norm_words(text: str) -> list[str]:
    """The text's words as `vocabulary.normalize` gives them, numbers written as words ("5" ->
    "five")."""
    return [NUMBER_WORDS[int(w) - 1] if w.isdigit() and 1 <= int(w) <= len(NUMBER_WORDS)
            else w for w in normalize(text)]


def reply_window_s(speech_s: float | None) -> float:
    """The encoder window a reply of `speech_s` seconds of speech is heard in: `REPLY_WINDOW_S`,
    or `WINDOW_S` for a word or two (under `SHORT_REPLY_S`, or unknown), whose n-best the short
    window changes (piper's "undo" lost "Undo." from its 5-best at 10 s)."""
    if speech_s is None or speech_s < SHORT_REPLY_S:
        return WINDOW_S
    return REPLY_WINDOW_S


def collapse_repeats(text: str) -> str:
    """`text` once when whisper wrote it over again ("Yes. Yes. Yes." -> "Yes."; "merge two
    and three merge two and three merge" -> "merge two and three"): the whole text made of
    one run of words said two or more times, the last time perhaps cut short by the token
    budget. Anything else is returned as it is."""
    words = _norm_words(text)
    n = len(words)
    for size in range(1, n // 2 + 1):
        unit = words[:size]
        if all(words[i] == unit[i % size] for i in range(n)):
            # the first `size` words of the original text, with their punctuation
            sentences = [m.group(0) for m in _SENTENCE.finditer(text) if m.group(0).strip()]
            head, count = [], 0
            for sentence in sentences:
                head.append(sentence)
                count += len(_norm_words(sentence))
                if count >= size:
                    break
            if count == size:
                return "".join(head).strip()
            return " ".join(text.split()[:size]).strip().rstrip(",;:")
    return text


def _confidence(avg_logprob: float, no_speech_prob: float) -> float:
    """A hypothesis's confidence in [0, 1]: its mean token probability, discounted by the
    probability that the clip holds no speech at all."""
    return float(min(1.0, max(0.0, math.exp(avg_logprob) * (1.0 - no_speech_prob))))


def _token_budget(speech_s: float) -> int:
    """Tokens a pass may write for `speech_s` seconds of speech.

    About 4 words (6 tokens) a second is fast speech; a tighter budget also cuts hallucinated
    continuations short, which were most of the decoding time.
    """
    return int(6 + 7 * speech_s)


def _window_token_budget(speech_s: float) -> int:
    """`_token_budget` for a clip faster-whisper decodes in windows: it applies the budget to
    each 30 s window, and a window's prompt plus its budget must stay within the model's 448
    tokens (the whole clip's budget passed that on a 264 s recording, and whisper raised)."""
    return min(_token_budget(speech_s), _token_budget(MODEL_WINDOW_S))


def _avg_logprob(result, ids: list[int]) -> float:
    """faster-whisper's avg_logprob (sum over the tokens and the end token, per token) from
    CTranslate2's length-normalised score."""
    return float(result.scores[0]) * len(ids) / (len(ids) + 1)


_tokenizers: dict[tuple[int, str], object] = {}
_suppressed_ids: dict[int, list[int]] = {}


def _tokenizer(model, language: str):
    """faster-whisper's tokenizer of `model` for transcribing `language` (built once)."""
    key = (id(model), language)
    if key not in _tokenizers:
        from faster_whisper.tokenizer import Tokenizer  # deferred: see load_model

        _tokenizers[key] = Tokenizer(model.hf_tokenizer, model.model.is_multilingual,
                                     task="transcribe", language=language)
    return _tokenizers[key]


def _suppressed(tokenizer) -> list[int]:
    """Tokens the decoder may not write (built once per tokenizer): faster-whisper's default
    set, and text tokens holding CJK, Hangul or full-width characters, or a piece of one."""
    key = id(tokenizer)
    if key not in _suppressed_ids:
        from faster_whisper.transcribe import get_suppressed_tokens  # deferred: see load_model

        texts = tokenizer.tokenizer.decode_batch([[i] for i in range(tokenizer.eot)])
        non_latin = {
            i for i, text in enumerate(texts)
            if any(c == "\ufffd" or "\u2e80" <= c <= "\u9fff" or "\uac00" <= c <= "\ud7af"
                   or "\uff00" <= c <= "\uffef" for c in text)}
        _suppressed_ids[key] = sorted(set(get_suppressed_tokens(tokenizer, [-1])) | non_latin)
    return _suppressed_ids[key]
