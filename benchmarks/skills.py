"""Skill-parameter figures (issue 6): geometry on synthetic paths, daemons on the real demos.

Run: `.venv/bin/python benchmarks/skills.py` (about 3-6 minutes on 2 shared cores);
`--only geometry` or `--only demos` runs one part, `--demo NAME` one demonstration,
`--positions body|hand_model|both` the position source(s) without depth (default both).

Geometry (known truth, Monte Carlo, seeded): hand paths sampled every frame (the daemons'
`fit_step`=1 for fitted paths) or every 5th frame of a 2-3 s hinge / 1.5-2.5 s slide motion
at 30 fps, with ease-in-out timing (the hand rests at both ends), isotropic Gaussian noise of
3 / 5 / 10 mm plus 5 % outliers displaced by
5 cm (a hand mistaken for the other, a depth sample on the background), cleaned and fitted
exactly as the daemons do (`clean_trajectory`, then `fit_circle_3d` / `fit_line`).
- Hinge: random axis orientation, radius 0.25-0.60 m, swept angle 50-100 degrees. Targets:
  axis within 5 degrees, centre within 2 cm, radius within 5 %.
- Slide: random direction, 0.15-0.45 m. Target: direction within 5 degrees.
5 mm is the realistic level for a Kinect-class depth camera at about 1 m with the hand's
keypoints averaged over the palm; 10 mm is a pessimistic one.

Real demonstrations (../shared/data/demos; 640x360, no depth): segments are the stretches
between consecutive annotated stop frames (the last one ends at the annotated end of motion),
each labelled with the instruction that starts it; one GMR operation per video.
- laterality per operation (`determine_laterality`), against the expected right hand for place
  and throw (the demonstrator faces the camera), and whether every segment agrees;
- hands found in the frames the parameters need (first/last and the trajectory's frames);
- Labanotation present at the segments' starts and ends (the arms are in view in every place
  and throw frame; in shelf the body is mostly out of view), how many of its arm segments are
  estimates (their shoulder or elbow out of view), and its agreement with the hand annotation
  in benchmarks/annotations/laban.json (how it was made is written in the file): per annotated
  arm segment at a segment end, the same direction (exact) or a neighbouring one (within 45
  degrees, e.g. forward-low for place-low; the annotation's own doubts are of that size);
  totals over the demos at the end;
- the marker's world frame in shelf (frames seen, reprojection error, scatter, its distance);
- position coverage (start/end positions and trajectories not null) per position source;
- wall time per task.
Timing on a shared machine is noisy.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO_ROOT))

from ites_agent.config import Settings, load_settings  # noqa: E402
from ites_agent.perception import daemons  # noqa: E402
from ites_agent.perception import geometry as G  # noqa: E402
from ites_agent.perception.geometry import Intrinsics  # noqa: E402
from ites_agent.perception.laban import direction_angle, near_direction  # noqa: E402
from ites_agent.perception.pose import default_pose_estimator  # noqa: E402
from ites_agent.pipeline.inputs import hand_detector  # noqa: E402

DEFAULT_DEMOS = REPO_ROOT.parent / "shared" / "data" / "demos"
LABAN_ANNOTATIONS = REPO_ROOT / "benchmarks" / "annotations" / "laban.json"
LABAN_TUNED_ON = ("place", "throw")
"""The demos the Labanotation method was tuned on (session 6: the forearm from the image, the
side from the manipulating hand, the squeezed-pose check); shelf was held out, and its figure
is printed apart so the tuning does not flatter the result."""


# ----------------------------------------------------------------------------- geometry


def _random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _noisy(rng, pts: np.ndarray, sigma: float, outliers: float = 0.05) -> np.ndarray:
    out = pts + rng.normal(0.0, sigma, pts.shape)
    n_out = int(round(outliers * len(pts)))
    for k in rng.choice(len(pts), n_out, replace=False):
        out[k] += 0.05 * _random_unit(rng)
    return out


def hinge_trial(rng, sigma: float, step: int) -> tuple[float, float, float, float]:
    """Errors (axis deg, centre cm, radius %, angle deg) of one random hinge."""
    axis = _random_unit(rng)
    e1 = G.unit(np.cross(axis, _random_unit(rng)))
    e2 = np.cross(axis, e1)
    r = rng.uniform(0.25, 0.60)
    sweep = np.radians(rng.uniform(50, 100))
    n = int(rng.integers(60, 91)) // step  # 2-3 s at 30 fps
    # a hand starts and stops slowly: angles follow a smooth ease-in-out profile
    s = (1 - np.cos(np.linspace(0, np.pi, n))) / 2
    centre = rng.uniform([-0.3, -0.3, 0.8], [0.3, 0.3, 1.5])
    pts = centre + r * (np.outer(np.cos(sweep * s), e1) + np.outer(np.sin(sweep * s), e2))
    _, clean, _ = G.clean_trajectory(range(n), _noisy(rng, pts, sigma))
    fit = G.fit_circle_3d(clean)
    axis_err = float(np.degrees(np.arccos(np.clip(fit.axis @ axis, -1, 1))))
    return (axis_err, float(np.linalg.norm(fit.center - centre)) * 100,
            abs(fit.radius_m - r) / r * 100, abs(fit.angle_deg - np.degrees(sweep)))


def slide_trial(rng, sigma: float, step: int) -> tuple[float, float]:
    """Errors (direction deg, distance cm) of one random slide."""
    d = _random_unit(rng)
    dist = rng.uniform(0.15, 0.45)
    n = int(rng.integers(45, 76)) // step  # 1.5-2.5 s at 30 fps
    s = (1 - np.cos(np.linspace(0, np.pi, n))) / 2
    pts = rng.uniform([-0.3, -0.3, 0.8], [0.3, 0.3, 1.5]) + np.outer(s * dist, d)
    _, clean, _ = G.clean_trajectory(range(n), _noisy(rng, pts, sigma))
    fit = G.fit_line(clean)
    err = float(np.degrees(np.arccos(np.clip(fit.direction @ d, -1, 1))))
    return err, abs(fit.distance_m - dist) * 100


def _stat(label: str, values: np.ndarray, unit_: str, target: float | None) -> None:
    line = (f"  {label} median {np.median(values):5.2f} {unit_:3s} "
            f"p95 {np.percentile(values, 95):5.2f}")
    if target is not None:
        line += f"  within {target} {unit_}: {np.mean(values <= target) * 100:5.1f} %"
    print(line)


def run_geometry(trials: int) -> dict:
    """Print the synthetic geometry figures; returns them."""
    print("== geometry on synthetic paths (known truth) ==")
    rng = np.random.default_rng(6)
    results = {}
    for step, sigma_mm in ((1, 3), (1, 5), (1, 10), (5, 3), (5, 5)):
        sigma = sigma_mm / 1000
        h = np.array([hinge_trial(rng, sigma, step) for _ in range(trials)])
        sl = np.array([slide_trial(rng, sigma, step) for _ in range(trials)])
        ok_all = np.mean((h[:, 0] <= 5) & (h[:, 1] <= 2) & (h[:, 2] <= 5)) * 100
        ok_s = np.mean(sl[:, 0] <= 5) * 100
        print(f"every {'frame' if step == 1 else f'{step}th frame'} (fit_step={step}), noise "
              f"{sigma_mm:2d} mm + 5% outliers, {trials} trials each:")
        rows = (("hinge axis  ", 0, "deg", 5), ("hinge centre", 1, "cm", 2),
                ("hinge radius", 2, "%", 5), ("hinge angle ", 3, "deg", None))
        for label, col, unit_, target in rows:
            _stat(label, h[:, col], unit_, target)
        print(f"  hinge all three targets met: {ok_all:5.1f} %")
        _stat("slide dir.  ", sl[:, 0], "deg", 5)
        _stat("slide dist. ", sl[:, 1], "cm", None)
        results[(step, sigma_mm)] = {
            "axis_deg_median": float(np.median(h[:, 0])),
            "centre_cm_median": float(np.median(h[:, 1])),
            "radius_pct_median": float(np.median(h[:, 2])),
            "hinge_ok_pct": float(ok_all), "slide_ok_pct": float(ok_s),
        }
    return results


# ----------------------------------------------------------------------------- real demos


def demo_segments(video: dict) -> list[tuple[str, int, int, str]]:
    """(label, start, end, text) per step: from its stop frame to the next one."""
    steps = video["steps"]
    out = []
    for k, st in enumerate(steps):
        start = st["stop_frame"]
        end = steps[k + 1]["stop_frame"] if k + 1 < len(steps) else video["motion_end_frame"]
        out.append((st["label"], start, end, st.get("sentence") or st["text"]))
    return out


def _object_of(text: str) -> str | None:
    words = text.lower().rstrip(".").split()
    if "the" in words and words.index("the") + 1 < len(words):
        return words[words.index("the") + 1]
    return None


def load_laban_annotations(path: Path = LABAN_ANNOTATIONS) -> dict[tuple[str, int], dict]:
    """(demo, frame) -> {arm segment: direction} of the hand annotation."""
    data = json.loads(path.read_text())
    return {(f["demo"], int(f["frame"])): f["arms"] for f in data["frames"]}


class LabanTally:
    """Labanotation at segment ends: presence, estimates, agreement with the annotation."""

    def __init__(self) -> None:
        self.ends = self.present = self.segments = self.estimated = 0
        self.compared = self.exact = self.near = self.annotated = 0
        self.by_pose: dict[str, int] = defaultdict(int)
        self.misses: list[str] = []
        """One line per compared arm segment that is not the annotated direction."""

    def add(self, param, annotated: dict | None, where: str = "") -> None:
        """One segment end's `ParamValue` and the annotation of its frame (or None)."""
        self.ends += 1
        value = param.value
        extra = param.extra or {}
        if value is not None:
            self.present += 1
            self.segments += sum(v is not None for v in value.values())
            self.estimated += len(extra.get("estimated", {}))
            self.by_pose[extra.get("pose", "?")] += 1
        for seg, want in (annotated or {}).items():
            self.annotated += 1
            got = value.get(seg) if value is not None else None
            if got is None:
                continue
            self.compared += 1
            angle = direction_angle(got, want)
            self.exact += angle < 1e-6
            self.near += near_direction(got, want)
            if angle > 1e-6:
                self.misses.append(f"{where} {seg}: {got}, annotated {want} ({angle:.0f} deg)")

    def merge(self, other: LabanTally) -> None:
        """Add another tally's counts to this one."""
        for k in ("ends", "present", "segments", "estimated", "compared", "exact", "near",
                  "annotated"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        for k, v in other.by_pose.items():
            self.by_pose[k] += v
        self.misses += other.misses

    def lines(self) -> list[str]:
        """The printed figures."""
        pct = 100 * self.present / max(self.ends, 1)
        c = max(self.compared, 1)
        return [
            f"Labanotation present at segment ends: {self.present}/{self.ends} ({pct:.0f} %); "
            f"arm segments given: {self.segments}/{4 * self.ends}, of which estimated "
            f"(shoulder or elbow out of view, or the elbow unsure): {self.estimated}; poses by "
            f"{dict(sorted(self.by_pose.items()))}",
            f"agreement with the hand annotation: {self.compared} of {self.annotated} "
            f"annotated arm segments given; same direction {self.exact}/{self.compared} "
            f"({100 * self.exact / c:.0f} %), within one neighbouring direction (45 deg) "
            f"{self.near}/{self.compared} ({100 * self.near / c:.0f} %)",
        ]


class CountedPose:
    """The process's pose estimator, counting its model runs and the process's CPU time during
    them, for the pose cost per frame (the calls stage 2 makes; nothing else runs meanwhile)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.region_runs = self.detections = 0
        self.cpu_s = 0.0

    def in_region(self, rgb, region):
        """See `pose.MediaPipePose.in_region`."""
        t = time.process_time()
        try:
            return self.inner.in_region(rgb, region)
        finally:
            self.cpu_s += time.process_time() - t
            self.region_runs += 1

    def detect(self, rgb):
        """See `pose.MediaPipePose.detect`."""
        t = time.process_time()
        try:
            return self.inner.detect(rgb)
        finally:
            self.cpu_s += time.process_time() - t
            self.detections += 1


def run_demos(demos_dir: Path, only: str | None, position_modes: list[str],
              show_misses: bool = False) -> None:
    """Print the figures on the real demonstrations."""
    gt = json.loads((demos_dir / "ground_truth.json").read_text())
    settings = load_settings()
    t0 = time.perf_counter()
    detector = hand_detector(settings)  # the one `ites encode` configures from the settings
    with detector.pool.lend():
        pass
    poses = CountedPose(default_pose_estimator())
    print(f"\n== real demonstrations ({demos_dir}) ==")
    print(f"models loaded in {time.perf_counter() - t0:.2f} s")
    expected = {"place": "right", "throw": "right"}
    annotations = load_laban_annotations()
    overall = LabanTally()
    by_demo: dict[str, LabanTally] = {}
    for video in gt["videos"]:
        name = video["name"]
        if only and name != only:
            continue
        path = demos_dir / video["file"]
        segs = demo_segments(video)
        size = (video["width"], video["height"])
        print(f"\n-- {name}: {len(segs)} segments --")
        t = time.perf_counter()
        world = daemons.find_world_frame(path, [s for _, s, _, _ in segs[:3]], settings.camera)
        tw = time.perf_counter() - t
        if world is None:
            print(f"world frame: no marker found ({tw:.2f} s)")
        else:
            origin_cam = -world.rotation.T @ world.translation
            z_cam = world.rotation.T @ np.array([0, 0, 1.0])
            print(f"world frame: marker {world.marker_id} seen in {len(world.frames)} of the "
                  f"frames tried ({list(world.frames)}), "
                  f"reprojection {world.reprojection_px:.2f} px, "
                  f"scatter {world.spread_m * 1000:.1f} mm, {np.linalg.norm(origin_cam):.2f} m "
                  f"from the camera, its z (table normal) in camera axes "
                  f"{np.round(z_cam, 2).tolist()} ({tw:.2f} s)")
        grasp_ends = [e for lab, _, e, _ in segs if lab == "GRASP"]
        t = time.perf_counter()
        lat = daemons.determine_laterality(path, grasp_ends, (segs[0][1], segs[-1][2]),
                                           detector=detector)
        tl = time.perf_counter() - t
        verdict = ""
        if name in expected:
            want = expected[name]
            verdict = "CORRECT" if lat.value == want else f"WRONG (expected {want})"
        print(f"laterality of the operation: {lat.value} {verdict} {lat.extra or ''} "
              f"{lat.reason or ''} ({tl:.2f} s)")
        for mode in position_modes:
            tally = _run_segments(path, segs, size, world, lat.value, mode, settings, detector,
                                  {f: a for (d, f), a in annotations.items() if d == name},
                                  poses)
            if mode == position_modes[0]:  # Labanotation does not depend on the position mode
                overall.merge(tally)
                by_demo[name] = tally
    for title, names in ((f"tuned on ({', '.join(LABAN_TUNED_ON)})", LABAN_TUNED_ON),
                         ("held out (not tuned on)",
                          [n for n in by_demo if n not in LABAN_TUNED_ON])):
        part = LabanTally()
        for n in names:
            if n in by_demo:
                part.merge(by_demo[n])
        if part.ends:
            shown = ", ".join(n for n in names if n in by_demo)
            print(f"\n== Labanotation, demos {title}: {shown} ==")
            for line in part.lines():
                print(f"  {line}")
    print("\n== Labanotation over the demos ==")
    for line in overall.lines():
        print(f"  {line}")
    n = max(len(_POSE_FRAMES), 1)
    print(f"  pose cost: {len(_POSE_FRAMES)} frames asked for, {poses.region_runs} landmark "
          f"runs and {poses.detections} detections, {1000 * poses.cpu_s / n:.0f} ms CPU per "
          f"frame (process CPU time during the pose model's calls)")
    if show_misses:
        print("  directions that differ from the annotation:")
        for line in overall.misses:
            print(f"    {line}")


_POSE_FRAMES: list[tuple[str, int]] = []
"""(video, frame) of each pose asked for, once per segment that asked (each segment has its own
findings here, so a boundary frame two segments share counts twice, as it runs twice)."""


def _run_segments(path, segs, size, world, laterality, mode, settings: Settings, detector,
                  annotated: dict[int, dict], poses=None) -> LabanTally:
    intr = Intrinsics.from_camera(settings.camera)
    perception = settings.perception.model_copy(update={"positions_without_depth": mode})
    need = found = 0
    laban = LabanTally()
    pos_ok = pos_total = traj_ok = traj_total = 0
    seg_sides = []
    times: dict[str, list[float]] = defaultdict(list)
    print(f"positions without depth: {mode}")
    for label, start, end, text in segs:
        ctx = daemons.SegmentContext(
            video=path, task=label, start_frame=start, end_frame=end, fps=30.0, frame_size=size,
            text=text, object_name=_object_of(text), object_attribute=None,
            laterality=laterality, depth=None, intrinsics=intr, world=world,
        )
        t = time.perf_counter()
        sp = daemons.SegmentPerception(ctx, detector, pose_estimator=poses, settings=perception)
        params = daemons.extract_with(sp)
        _POSE_FRAMES.extend((path.stem, f) for f in sp._poses)
        dt = time.perf_counter() - t
        times[label].append(dt)
        needed = set(sp.boundary_frames("start")[:1]) | set(sp.boundary_frames("end")[:1])
        if daemons.TASKS[label].extractions:  # the task's own parameters need its path
            needed |= set(sp.trajectory_frames())
        hits = sum(sp.hand_of(f, sp.side) is not None for f in needed)
        need += len(needed)
        found += hits
        for key, frame in (("start_laban", start), ("end_laban", end)):
            laban.add(params[key], annotated.get(frame), f"{path.stem} {frame} ({key})")
        for key in ("start_position", "end_position"):
            pos_total += 1
            pos_ok += params[key].value is not None
        if "hand_trajectory" in params:
            traj_total += 1
            traj_ok += params["hand_trajectory"].value is not None
        seg_sides.append(params["hand_laterality"].value)
        extra = ""
        if label == "GRASP":
            g = params["grasp_type"]
            ge = g.extra or {}
            extra = f" grasp {g.value} {ge.get('family')} {ge.get('confidence')}"
        traj = params.get("hand_trajectory")
        npts = len(traj.value) if traj is not None and traj.value else 0
        def mark(key: str, letter: str) -> str:
            return letter if params[key].value is not None else "-"

        print(f"  {label:7s} {start:4d}-{end:4d} hands {hits:2d}/{len(needed):2d}  laban "
              f"{mark('start_laban', 'S')}{mark('end_laban', 'E')}"
              f"  pos {mark('start_position', 'S')}{mark('end_position', 'E')}"
              f" traj {npts:2d} pts"
              f"  [{params['start_position'].coordinate_system}]{extra}  {dt:.2f} s")
    share = 100 * found / max(need, 1)
    print(f"  hands found in the frames that need them: {found}/{need} ({share:.0f} %)")
    for line in laban.lines():
        print(f"  {line}")
    print(f"  start/end positions: {pos_ok}/{pos_total}; trajectories: {traj_ok}/{traj_total}")
    print(f"  hand_laterality per segment: {sorted(set(map(str, seg_sides)))}")
    per_task = ", ".join(f"{k} {np.mean(v):.2f} s (n={len(v)})" for k, v in sorted(times.items()))
    total = sum(sum(v) for v in times.values())
    print(f"  time per task: {per_task}; all segments {total:.1f} s")
    return laban


def main() -> None:
    """Command line: which parts to run."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["geometry", "demos"])
    ap.add_argument("--demo", help="one demonstration (place, shelf, throw)")
    ap.add_argument("--demos-dir", type=Path, default=DEFAULT_DEMOS)
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--positions", choices=["body", "hand_model", "both"], default="both")
    ap.add_argument("--laban-misses", action="store_true",
                    help="list each Labanotation direction that differs from the annotation")
    args = ap.parse_args()
    if args.only in (None, "geometry"):
        run_geometry(args.trials)
    if args.only in (None, "demos"):
        if not (args.demos_dir / "ground_truth.json").is_file():
            print(f"real demonstrations not found in {args.demos_dir}; skipped")
            return
        modes = ["hand_model", "body"] if args.positions == "both" else [args.positions]
        run_demos(args.demos_dir, args.demo, modes, args.laban_misses)


if __name__ == "__main__":
    main()
