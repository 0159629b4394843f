"""Trained models as deterministic .npz files: plain arrays, no pickle, the same bytes for the
same model (fixed zip times), written atomically.

Why one writer: the task recognizer and the reply-intent classifier both commit their trained
arrays to the repository, and a rebuild must be byte-identical to be reviewable.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

FIXED_ZIP_TIME = (1980, 1, 1, 0, 0, 0)
"""Every member's time stamp, so a rebuild writes the same bytes."""


def write_arrays(path: Path, arrays: dict[str, np.ndarray]) -> int:
    """Write `arrays` as `path` (an .npz: one `NAME.npy` member each); returns its size."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, arr, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=FIXED_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())
    tmp.replace(path)
    return path.stat().st_size
