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
  and throw frame; in shelf the body is mostly out of view);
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

from ites_agent.perception import geometry as G  # noqa: E402

DEFAULT_DEMOS = REPO_ROOT.parent / "shared" / "data" / "demos"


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


def run_demos(demos_dir: Path, only: str | None, position_modes: list[str]) -> None:
    """Print the figures on the real demonstrations."""
    from ites_agent.config import get_settings
    from ites_agent.perception import daemons
    from ites_agent.perception.geometry import Intrinsics
    from ites_agent.perception.hands import default_hand_detector
    from ites_agent.perception.pose import default_pose_estimator

    gt = json.loads((demos_dir / "ground_truth.json").read_text())
    settings = get_settings()
    t0 = time.perf_counter()
    default_hand_detector()
    default_pose_estimator()
    print(f"\n== real demonstrations ({demos_dir}) ==")
    print(f"models loaded in {time.perf_counter() - t0:.2f} s")
    expected = {"place": "right", "throw": "right"}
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
        lat = daemons.determine_laterality(path, grasp_ends, (segs[0][1], segs[-1][2]))
        tl = time.perf_counter() - t
        verdict = ""
        if name in expected:
            want = expected[name]
            verdict = "CORRECT" if lat.value == want else f"WRONG (expected {want})"
        print(f"laterality of the operation: {lat.value} {verdict} {lat.extra or ''} "
              f"{lat.reason or ''} ({tl:.2f} s)")
        for mode in position_modes:
            settings.perception.positions_without_depth = mode
            _run_segments(path, segs, size, world, lat.value, mode, daemons, Intrinsics)


def _run_segments(path, segs, size, world, laterality, mode, daemons, Intrinsics) -> None:
    from ites_agent.config import get_settings

    intr = Intrinsics.from_camera(get_settings().camera)
    need = found = 0
    laban_present = laban_total = 0
    arms_present = arms_total = 0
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
        sp = daemons.SegmentPerception(ctx)
        params = daemons.extract_with(sp)
        dt = time.perf_counter() - t
        times[label].append(dt)
        needed = set(sp.boundary_frames("start")[:1]) | set(sp.boundary_frames("end")[:1])
        if daemons.TASKS[label].extractions:  # the task's own parameters need its path
            needed |= set(sp.trajectory_frames())
        hits = sum(sp.hand_of(f, sp.side) is not None for f in needed)
        need += len(needed)
        found += hits
        for key in ("start_laban", "end_laban"):
            laban_total += 1
            v = params[key].value
            if v is not None:
                laban_present += 1
                arms_present += sum(x is not None for x in v.values())
            arms_total += 4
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
    print(f"  Labanotation present at segment ends: {laban_present}/{laban_total}; arm segments "
          f"given: {arms_present}/{arms_total}")
    print(f"  start/end positions: {pos_ok}/{pos_total}; trajectories: {traj_ok}/{traj_total}")
    print(f"  hand_laterality per segment: {sorted(set(map(str, seg_sides)))}")
    per_task = ", ".join(f"{k} {np.mean(v):.2f} s (n={len(v)})" for k, v in sorted(times.items()))
    total = sum(sum(v) for v in times.values())
    print(f"  time per task: {per_task}; all segments {total:.1f} s")


def main() -> None:
    """Command line: which parts to run."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=["geometry", "demos"])
    ap.add_argument("--demo", help="one demonstration (place, shelf, throw)")
    ap.add_argument("--demos-dir", type=Path, default=DEFAULT_DEMOS)
    ap.add_argument("--trials", type=int, default=300)
    ap.add_argument("--positions", choices=["body", "hand_model", "both"], default="both")
    args = ap.parse_args()
    if args.only in (None, "geometry"):
        run_geometry(args.trials)
    if args.only in (None, "demos"):
        if not (args.demos_dir / "ground_truth.json").is_file():
            print(f"real demonstrations not found in {args.demos_dir}; skipped")
            return
        modes = ["hand_model", "body"] if args.positions == "both" else [args.positions]
        run_demos(args.demos_dir, args.demo, modes)


if __name__ == "__main__":
    main()
