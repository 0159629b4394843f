"""The speaker interface: text in, audio out, and playing it when there is somewhere to play.

Why `synthesize` and `speak` are separate: tests, benchmarks and headless runs need the audio
(to measure it, to feed it to a recognizer) without a sound card, and the listener needs to
know exactly when the agent's voice is playing so that it does not hear it as the user
(`listening.HalfDuplex` gates the microphone around `speak`). This module knows no engine:
the engines import it, and `registry.make_speaker` finds them by name.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from typing import Protocol, runtime_checkable

import numpy as np

from ites_agent.config import redact
from ites_agent.errors import DeviceNotFound, EngineUnavailable

log = logging.getLogger(__name__)


@runtime_checkable
class Speaker(Protocol):
    """A voice for the agent."""

    name: str

    def synthesize(self, text: str) -> tuple[np.ndarray, int]:
        """Mono float32 samples in [-1, 1] and their rate."""
        ...

    def speak(self, text: str) -> None:
        """Say `text` through the output device (blocking), or only synthesize and log it."""
        ...


def stream(speaker: Speaker, text: str) -> Iterator[tuple[np.ndarray, int]]:
    """`text` as audio pieces (samples, rate) in order, each as soon as it is made: a sentence
    at a time for a speaker that has `stream` (piper), else all of it at once. Why: the voice
    loop starts playing the first sentence while the next is being synthesized, so the user
    hears the answer begin after one sentence's synthesis, not the whole answer's."""
    for part in first_clause(text):
        yield from sentences(speaker, part)


def sentences(speaker: Speaker, text: str) -> Iterator[tuple[np.ndarray, int]]:
    """`text` as audio pieces, uncut: a sentence at a time for a speaker that has `stream`
    (piper), else all at once (empty audio left out)."""
    pieces = getattr(speaker, "stream", None)
    if pieces is not None:
        yield from (piece for piece in pieces(text) if len(piece[0]))
        return
    samples, rate = speaker.synthesize(text)
    if len(samples):
        yield samples, rate


#: Where a long first sentence may be cut for its first piece (a comma, colon or semicolon
#: followed by a space).
_CLAUSE_END = re.compile(r"[,;:](?=\s)")


def first_clause(text: str, least_words: int = 2) -> list[str]:
    """`text` as its first clause and the rest ("Did you mean:", "leave segment 3 out?"),
    or whole when the first sentence has no clause of at least `least_words` words before
    its end. Why: the answer starts when its first piece is synthesized, and a sentence such
    as the help ("You can say yes or no; ignore segment 2, ...") takes seconds on two cores;
    its first clause takes a fraction. Only the first is cut: the rest keeps its sentences'
    intonation."""
    sentence_end = re.search(r"[.!?](\s|$)", text)
    for m in _CLAUSE_END.finditer(text):
        if sentence_end is not None and m.start() > sentence_end.start():
            break
        head, rest = text[: m.end()].strip(), text[m.end():].strip()
        if len(head.split()) >= least_words and rest:
            return [head, rest]
    return [text]


def _sounddevice():
    """sounddevice, or None when PortAudio is missing (then nothing can play or record)."""
    try:
        import sounddevice  # deferred: optional, and loading PortAudio probes the sound system
    except (ImportError, OSError):  # OSError: libportaudio2 is not installed
        return None
    return sounddevice


def has_output_device(device: str | int | None = None) -> bool:
    """Whether something can play sound here (a named device, or the default one)."""
    sd = _sounddevice()
    if sd is None:
        return False
    try:
        if device is None:
            sd.query_devices(kind="output")
        else:
            find_output(device)
        return True
    except (ValueError, sd.PortAudioError, DeviceNotFound):
        return False


def find_output(device: str | int) -> int:
    """Index of the output device named (in part) or numbered `device`."""
    sd = _sounddevice()
    outputs = (
        []
        if sd is None
        else [(i, d) for i, d in enumerate(sd.query_devices()) if d["max_output_channels"] > 0]
    )
    for i, d in outputs:
        if str(device) == str(i) or str(device).lower() in d["name"].lower():
            return i
    raise DeviceNotFound(
        f"no output device matches {device!r} "
        f"(found: {', '.join(d['name'] for _, d in outputs) or 'none'})"
    )


def play(samples: np.ndarray, sample_rate: int, device: str | int | None = None) -> bool:
    """Play and wait until done; False (and nothing played) when there is no output device."""
    if len(samples) == 0 or not has_output_device(device):
        return False
    sd = _sounddevice()
    index = None if device is None else find_output(device)
    try:
        sd.play(
            np.asarray(samples, dtype=np.float32), int(sample_rate), device=index, blocking=True
        )
    except sd.PortAudioError as exc:
        log.warning("could not play sound (%s)", exc)
        return False
    return True


class SpeakerBase:
    """`speak` = `synthesize` + `play`; engines implement `synthesize`."""

    name = "base"
    output_device: str | int | None = None

    def synthesize(self, text: str) -> tuple[np.ndarray, int]:  # pragma: no cover - abstract
        """Mono float32 samples and their rate."""
        raise NotImplementedError

    def speak(self, text: str) -> None:
        """Synthesize, then play, or log when nothing can play."""
        samples, rate = self.synthesize(text)
        if not play(samples, rate, self.output_device):
            log.info("(no output device) %s would say: %s", self.name, text)


class FallbackSpeaker(SpeakerBase):
    """The configured voice, and an offline one after its first failure (logged once)."""

    def __init__(self, primary: Speaker, fallback_factory) -> None:
        self.primary = primary
        self._fallback_factory = fallback_factory
        self._fallback: Speaker | None = None
        self.fallback_reason: str | None = None

    @property
    def name(self) -> str:  # type: ignore[override]
        """The voice that speaks now."""
        if self.fallback_reason is None:
            return self.primary.name
        return f"{self.fallback.name} (fallback from {self.primary.name})"

    @property
    def fallback(self) -> Speaker:
        """The offline voice, built on first need."""
        if self._fallback is None:
            self._fallback = self._fallback_factory()
        return self._fallback

    def synthesize(self, text: str) -> tuple[np.ndarray, int]:
        """The primary's audio, or the fallback's once the primary has failed."""
        if self.fallback_reason is None:
            try:
                return self.primary.synthesize(text)
            except EngineUnavailable as exc:
                self.fallback_reason = redact(str(exc))
                log.warning(
                    "%s failed (%s); speaking with %s instead",
                    self.primary.name,
                    self.fallback_reason,
                    self.fallback.name,
                )
        return self.fallback.synthesize(text)

    def speak(self, text: str) -> None:
        """Synthesize, then play, or log when nothing can play."""
        samples, rate = self.synthesize(text)
        device = getattr(self.primary, "output_device", None)
        if not play(samples, rate, device):
            log.info("(no output device) %s would say: %s", self.name, text)
