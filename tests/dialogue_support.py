"""Helpers shared by the dialogue and TUI tests: small sessions built in code, a tiny video.

A test that needs the real pipeline uses the real demonstrations (see test_dialogue_demos.py);
these are for the logic of the manager and the screens, where a session of a few segments with
known transcripts makes every answer predictable.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ites_agent import pipeline
from ites_agent.config import Settings
from ites_agent.dialogue.actions import Action, Emit, Run
from ites_agent.dialogue.events import JobDone
from ites_agent.dialogue.jobs import number_warnings
from ites_agent.session import Inputs, SegmentRecord, Session

#: (transcript, proposal) of the segments of the small session: an approach with no speech,
#: a sentence spoken across two pauses, a retreat with no speech, like the real recordings.
PLACE_LIKE = [
    (None, "ignore"),
    ("Grasp the spam.", None),
    ("Pick up the", "merge_next"),
    ("spam.", None),
    ("Place the spam.", None),
    ("Release the spam.", None),
    (None, "ignore"),
]


def make_video(path: Path, n_frames: int = 240, width: int = 160, height: int = 90) -> Path:
    """A small MJPG video of a ball moving over a table (deterministic frames)."""
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (width, height))
    for i in range(n_frames):
        frame = np.zeros((height, width, 3), np.uint8)
        frame[:] = (40, 60, 30)
        cv2.rectangle(frame, (0, height * 3 // 4), (width, height), (90, 90, 90), -1)
        x = int(20 + (width - 40) * i / max(1, n_frames - 1))
        cv2.circle(frame, (x, height // 2), height // 7, (30, 140, 230), -1)
        writer.write(frame)
    writer.release()
    return path


def make_session(root: Path, segments=PLACE_LIKE, video: Path | None = None,
                 fps: float = 30.0, frames_per_segment: int = 30) -> Session:
    """A session at stage `transcribed` with the given (transcript, proposal) segments."""
    if root.exists():
        shutil.rmtree(root)
    session = Session.create(root, Inputs(video=str(video) if video else None))
    session.state.fps = fps
    session.state.n_frames = frames_per_segment * len(segments)
    session.state.frame_size = (160, 90)
    for i, (text, proposal) in enumerate(segments, start=1):
        start = (i - 1) * frames_per_segment
        end = start + frames_per_segment - 1
        session.state.segments.append(SegmentRecord(
            index=i, start_frame=start, end_frame=end, start_s=round(start / fps, 3),
            end_s=round(end / fps, 3), transcript=text, transcript_engine="typed",
            proposal=proposal,
            proposal_reason={"ignore": "no instruction was spoken",
                             "merge_next": "its sentence goes on in the next pause"}.get(
                                 proposal or ""),
        ))
    session.state.stage = "transcribed"
    session.save()
    return session


class RealRecognitionExecutor:
    """Runs the dialogue's jobs: recognition with the real task recognizer; stage 2 writes the
    task model from the recognized steps without skill-parameter daemons (they need video of a
    person), so the dialogue's own logic is what these tests check."""

    def __init__(self, session: Session, settings: Settings | None = None) -> None:
        self.session = session
        self.settings = settings if settings is not None else Settings()
        self.jobs: list[str] = []

    def __call__(self, action: Action, *_args, **_kw) -> JobDone:
        if isinstance(action, Run) and action.job == "recognize":
            self.jobs.append("recognize")
            warnings = pipeline.recognize_tasks(self.session, self.settings)
            return JobDone("recognize", warnings=tuple(number_warnings(self.session, warnings)))
        if isinstance(action, Emit):
            self.jobs.append("stage2")
            pipeline.recognize_tasks(self.session, self.settings)
            model = pipeline.build_task_model(self.session, {})
            out = action.path or self.session.path("taskmodel.json")
            model.write(out)
            self.session.state.taskmodel_file = str(Path(out).resolve())
            self.session.save()
            return JobDone("stage2", path=Path(out))
        raise AssertionError(f"unexpected job {action!r}")


# -- the real demonstrations: stage 1 and `encode --yes` once per test session ------------------


@dataclass
class Demo:
    """A demonstration's stage-1 session folder, its `encode --yes` model, the skill cache."""

    stage1: Path
    encoded: Path
    skills: dict


class Demos:
    """Stage 1 and `encode --yes` of each demonstration, made on first use."""

    def __init__(self, demos_dir: Path, root: Path) -> None:
        from ites_agent.config import load_settings

        self.demos_dir, self.root = demos_dir, root
        self.settings = load_settings()
        self._made: dict[str, Demo] = {}

    def get(self, name: str) -> Demo:
        """Stage 1 of `name` and its task model as `ites encode --yes` writes it."""
        from ites_agent import editing, pipeline

        if name not in self._made:
            stage1 = self.root / f"{name}-stage1"
            session = pipeline.open_or_create_session(
                self.demos_dir / f"{name}.webm", session_dir=stage1, settings=self.settings)
            pipeline.run_stage1(session, self.settings)
            encoded_dir = self.root / f"{name}-encoded"
            shutil.copytree(stage1, encoded_dir)
            encoded = Session.open(encoded_dir)
            editing.accept_proposals(encoded)
            encoded.advance("reviewed")
            path = pipeline.run_stage2(encoded, self.settings, self.root / f"{name}-yes.json")
            self._made[name] = Demo(stage1, path, encoded.state.extra.get("skills", {}))
        return self._made[name]

    def copy(self, name: str, dest: Path) -> Session:
        """A copy of the stage-1 session of `name` in `dest`, with the skill cache."""
        demo = self.get(name)
        shutil.copytree(demo.stage1, dest)
        session = Session.open(dest)
        session.state.extra["skills"] = json.loads(json.dumps(demo.skills))
        session.save()
        return session


_DEMOS: dict[Path, Demos] = {}


def shared_demos(demos_dir: Path, tmp_path_factory) -> Demos:
    """One `Demos` per test session, shared by every test module that asks for it."""
    if demos_dir not in _DEMOS:
        _DEMOS[demos_dir] = Demos(demos_dir, tmp_path_factory.mktemp("dialogue-demos"))
    return _DEMOS[demos_dir]


def trim_recording(src: Path, dest: Path, seconds: float) -> Path:
    """The first `seconds` of a recording (video and its audio), re-encoded as webm: a real
    demonstration short enough for stage 1 to run inside a test in a few seconds."""
    import av

    with av.open(str(src)) as inp, av.open(str(dest), "w") as out:
        vin = inp.streams.video[0]
        ain = inp.streams.audio[0]
        vout = out.add_stream("libvpx", rate=round(float(vin.average_rate or 30)))
        vout.width, vout.height, vout.pix_fmt = vin.width, vin.height, "yuv420p"
        vout.bit_rate = 1_500_000
        vout.options = {"deadline": "realtime", "cpu-used": "8"}
        aout = out.add_stream("libopus", rate=48000)
        aout.layout = "mono"
        resampler = av.AudioResampler(format="s16", layout="mono", rate=48000)
        for frame in inp.decode(vin):
            if frame.time is not None and frame.time >= seconds:
                break
            for packet in vout.encode(frame.reformat(format="yuv420p")):
                out.mux(packet)
        for packet in vout.encode(None):
            out.mux(packet)
        inp.seek(0)
        for frame in inp.decode(ain):
            if frame.time is not None and frame.time >= seconds:
                break
            for chunk in resampler.resample(frame):
                chunk.pts = None
                for packet in aout.encode(chunk):
                    out.mux(packet)
        for packet in aout.encode(None):
            out.mux(packet)
    return dest
