"""The `--plot` picture: the motion signal with the stops, pauses and speech, as in the paper.

Drawn with matplotlib's Agg backend (no display needed). Top: the motion signal (thin) and the
curve the detector decided on (thick), on a log scale for the `ites` method, with the instruction
pauses shaded, each stop a vertical line and each segment numbered. Bottom: the speech intervals.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ites_agent.errors import MediaError
from ites_agent.perception.segmentation import SegmentationResult


def plot_segmentation(
    result: SegmentationResult, out: str | Path, *, title: str | None = None
) -> Path:
    """Write the picture to `out` (PNG, or any format matplotlib knows by the suffix)."""
    import matplotlib  # deferred: only plots need matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt  # deferred: only plots need matplotlib

    out = Path(out)
    fps = result.fps or 30.0
    t = np.arange(result.n_frames) / fps
    fig, (ax, sx) = plt.subplots(
        2, 1, figsize=(12, 4.6), sharex=True, gridspec_kw={"height_ratios": [4, 1]}
    )
    log_scale = result.method == "ites"
    floor = 1e-3
    signal = np.maximum(result.signal, floor) if log_scale else result.signal
    ax.plot(t, signal, color="#9ab", lw=0.7, label="motion signal")
    if result.curve is not None and len(result.curve) == result.n_frames:
        curve = np.maximum(result.curve, floor) if log_scale else result.curve
        ax.plot(t, curve, color="#1f4e79", lw=1.6, label="filtered")
    if log_scale:
        ax.set_yscale("log")
    for seg in result.segments:
        a, b = seg.pause
        if b > a:
            ax.axvspan(a / fps, (b + 1) / fps, color="#7cb342", alpha=0.18, lw=0)
    for k, stop in enumerate(result.stops):
        ax.axvline(stop / fps, color="#c62828", lw=1.2, label="stop" if k == 0 else None)
    top = ax.get_ylim()[1]
    for seg in result.segments:
        mid = (seg.start_s + seg.end_s) / 2
        ax.text(mid, top, str(seg.index + 1), ha="center", va="bottom", fontsize=9)
    ax.set_ylabel("motion (% of brightness)" if log_scale else "motion (luminance)")
    ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    default = f"{len(result.segments)} segments, {len(result.stops)} stops ({result.method})"
    ax.set_title(title or default, pad=14)
    for a, b in result.speech:
        sx.axvspan(a, b, color="#ef6c00", alpha=0.6, lw=0)
    sx.set_yticks([])
    sx.set_ylabel("speech")
    sx.set_xlabel("time (s)")
    sx.set_xlim(0, max(t[-1] if len(t) else 0, 1e-3))
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=110)
    except (OSError, ValueError) as exc:
        raise MediaError(out, f"cannot write the plot ({exc})") from None
    finally:
        plt.close(fig)
    return out
