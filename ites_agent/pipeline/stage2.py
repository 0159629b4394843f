"""Stage 2, after the review: tasks recognized in sequence, skill parameters, the task model.

Each task's parameters are cached in the session when found, so a resumed run redoes nothing
that was finished.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from ites_agent.config import Settings
from ites_agent.errors import TaskModelError
from ites_agent.language.sequence import operations, recognize_sequence
from ites_agent.perception import daemons
from ites_agent.pipeline.inputs import (
    Progress,
    hand_detector,
    load_depth,
    no_progress,
    session_intrinsics,
    session_motion,
    task_recognizer,
)
from ites_agent.pipeline.prefetch import PREFETCHES
from ites_agent.session import SegmentRecord, Session
from ites_agent.taskmodel import TASKS, SegmentRef, Task, TaskModel, inherit_parameters, new_task


def recognize_tasks(session: Session, settings: Settings) -> list[str]:
    """Recognize the kept segments' tasks in sequence; returns the sequence warnings.

    A task the user set (`task_from_user`) is kept as it is; objects carry across steps.
    """
    kept = session.kept_segments()
    texts = [s.transcript or "" for s in kept]
    fixed = {i: s.task for i, s in enumerate(kept) if s.task_from_user and s.task}
    result = recognize_sequence(texts, recognizer=task_recognizer(settings), fixed=fixed,
                                abstain_below=settings.language.abstain_below)
    for seg, step in zip(kept, result.steps, strict=True):
        if not seg.task_from_user:
            seg.task = step.task
            seg.task_confidence = round(float(step.confidence), 4)
        seg.object, seg.attribute = step.object, step.attribute
    warnings = [f"step {w.step_index + 1}: {w.message}" for w in result.warnings]
    session.state.extra["sequence_warnings"] = warnings
    session.save()
    return warnings


def steps(session: Session) -> list[SegmentRecord]:
    """Kept segments that are steps (talk recognized as NONE is not)."""
    return [s for s in session.kept_segments() if s.task and s.task != "NONE"]


def skill_parameters(
    session: Session, settings: Settings, progress: Progress
) -> dict[int, dict[str, Any]]:
    """Per step (segment index): {parameter: ParamValue}; cached in the session for resume."""
    todo_steps = steps(session)
    cache: dict[str, Any] = session.state.extra.setdefault("skills", {})
    video = Path(session.state.inputs.video)
    fps = float(session.state.fps)
    size = tuple(session.state.frame_size)
    intr = session_intrinsics(session, settings)
    motion = session_motion(session)
    depth = (load_depth(Path(session.state.inputs.depth), session.state.n_frames)
             if session.state.inputs.depth else None)
    world = daemons.find_world_frame(video, [s.start_frame for s in todo_steps[:3]],
                                     settings.camera, intrinsics=intr)

    findings = PREFETCHES.take(session)
    workers = max(1, settings.perception.workers)
    detector = hand_detector(settings)
    # the hands every operation's laterality vote looks at, on every core first
    groups = operations([s.task for s in todo_steps])
    votes = [([todo_steps[i].end_frame for i in group if todo_steps[i].task == "GRASP"],
              (todo_steps[group[0]].start_frame, todo_steps[group[-1]].end_frame))
             for group in groups]
    daemons.find_hands(video, [f for ends, span in votes
                               for f in daemons.laterality_frames(video, ends, span)],
                       findings, detector=detector, workers=workers)
    laterality: dict[int, Any] = {}
    for group, (grasp_ends, span) in zip(groups, votes, strict=True):
        value = daemons.determine_laterality(video, grasp_ends, span, detector=detector,
                                             known_hands=findings.hands)
        for i in group:
            laterality[todo_steps[i].index] = value

    def key(seg: SegmentRecord) -> str:
        return f"{seg.index}:{seg.task}:{seg.start_frame}-{seg.end_frame}"

    def context(seg: SegmentRecord) -> daemons.SegmentContext:
        lat = laterality.get(seg.index)
        return daemons.SegmentContext(
            video=video, task=seg.task, start_frame=seg.start_frame, end_frame=seg.end_frame,
            fps=fps, frame_size=size, text=seg.transcript or "", object_name=seg.object,
            object_attribute=seg.attribute,
            laterality=lat.value if lat is not None else None,
            depth=depth, intrinsics=intr, world=world, motion=motion,
        )

    def work(seg: SegmentRecord) -> tuple[SegmentRecord, dict[str, Any]]:
        lat = laterality.get(seg.index)
        params = daemons.extract_skill_parameters(context(seg), detector, findings=findings,
                                                  settings=settings.perception)
        if lat is not None:
            params["hand_laterality"] = lat
        return seg, {name: param_json(v) for name, v in params.items()}

    todo = [s for s in todo_steps if key(s) not in cache and s.task in TASKS]
    # the hands in every frame the tasks look at, frame by frame on every core (the segments'
    # work is uneven); what is left per segment is mostly arithmetic
    daemons.find_hands(video, [f for seg in todo for f in daemons.wanted_frames(
        daemons.SegmentPerception(context(seg), detector, findings=findings,
                                  settings=settings.perception), searched=False)],
                       findings, detector=detector, workers=workers)
    done = 0
    progress("extracting skill parameters", 0, len(todo))
    workers = max(1, min(workers, len(todo) or 1))
    # the longest segments first, so that no long one is left to run alone on one core at
    # the end (each segment's answer depends on its own frames, not on the order)
    longest_first = sorted(todo, key=lambda s: s.end_frame - s.start_frame, reverse=True)
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for seg, params in pool.map(work, longest_first):
            cache[key(seg)] = params
            session.save()
            done += 1
            progress("extracting skill parameters", done, len(todo))
    return {s.index: cache.get(key(s), {}) for s in todo_steps}


def param_json(value: Any) -> dict[str, Any]:
    """A ParamValue as plain JSON for the session cache."""
    out = {"value": _plain(value.value), "reason": value.reason,
           "coordinate_system": value.coordinate_system}
    extra = getattr(value, "extra", None)
    if extra:
        out["extra"] = _plain(extra)
    return out


def _plain(value: Any) -> Any:
    """numpy scalars and arrays to JSON-ready Python values."""
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def build_task_model(session: Session, skills: dict[int, dict[str, Any]]) -> TaskModel:
    """The task model of the session's steps, with inheritable parameters filled.

    A GRASP's prepre_grasp_position comes from the approach before it; a task's start_position,
    when its own daemon found none, from the previous task's end_position
    (`taskmodel.inherit_parameters`).
    """
    fps = float(session.state.fps)
    tasks: list[Task] = []
    for seg in steps(session):
        if seg.task not in TASKS:
            continue
        task = new_task(
            seg.task,
            segment=SegmentRef(start_frame=seg.start_frame, end_frame=seg.end_frame,
                               start_s=round(seg.start_frame / fps, 3),
                               end_s=round(seg.end_frame / fps, 3)),
            verbal_input=seg.transcript,
            recognition={"confidence": seg.task_confidence,
                         "engine": "user" if seg.task_from_user else "minilm",
                         "transcript_engine": seg.transcript_engine},
        )
        found = skills.get(seg.index, {})
        for name, param in task.parameters.items():
            got = found.get(name)
            if name == "target_object_name":
                param.value, param.source = seg.object, "verbal"
                param.reason = None if seg.object else "the instruction names no object"
                continue
            if name == "target_object_attribute":
                param.value, param.source = seg.attribute, "verbal"
                param.reason = None if seg.attribute else "the instruction gives no attribute"
                continue
            if got is None:
                param.reason = "no daemon extracts this parameter yet"
                continue
            param.value = got["value"]
            param.reason = got.get("reason") if got["value"] is None else None
            param.filled_by_daemon = got["value"] is not None
            param.source = "demonstration"
            if got.get("coordinate_system"):
                param.coordinate_system = got["coordinate_system"]
            for k, v in (got.get("extra") or {}).items():
                setattr(param, k, v)
        tasks.append(task)
    inherit_parameters(tasks)
    return TaskModel(rawdata_path=session.state.inputs.video, tasks=tasks)


def run_stage2(
    session: Session,
    settings: Settings,
    output: Path | None = None,
    progress: Progress | None = None,
) -> Path:
    """Recognize tasks, extract skill parameters, write the task model; returns its path."""
    progress = progress or no_progress
    recognize_tasks(session, settings)
    session.advance("recognized")
    if not any(seg.task in TASKS for seg in steps(session)):
        # An empty task model with exit 0 reads as success to a script (issue 16); the session
        # keeps every decision, so the user can review it again.
        raise TaskModelError(
            f"{session.state.inputs.video}: no step to write: none of the "
            f"{len(session.state.segments)} segments is a kept, recognized task; nothing written "
            f"(the session is kept: ites review {session.root})")
    skills = skill_parameters(session, settings, progress)
    model = build_task_model(session, skills)
    out = Path(output) if output else session.path("taskmodel.json")
    model.write(out)
    if out.resolve() != session.path("taskmodel.json").resolve():
        model.write(session.path("taskmodel.json"))
    session.state.taskmodel_file = str(out.resolve())
    session.advance("encoded")
    session.log("emitted", path=str(out))
    return out
