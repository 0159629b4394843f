"""Putting a folder of derived model files into the cache, safely against a crash or a race.

Why its own module: the whisper weights (joined from two PyPI parts) and the ONNX export of
MiniLM are both built in a temporary folder beside their place in the cache and then renamed
into it, so a killed build never leaves a half-written model that looks finished, and two
processes building at once both end with one complete folder.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path


def publish_folder(tmp: Path, dest: Path, complete: Callable[[Path], bool]) -> None:
    """Rename the finished `tmp` to `dest`, replacing an incomplete `dest`.

    `complete(dest)` says whether a folder already there is whole (another process finished
    first); then it is kept and `tmp` is left for the caller to remove.
    """
    os.chmod(tmp, 0o755)  # mkdtemp makes it private; model files are not secret
    if dest.exists():
        if complete(dest):
            return
        if dest.is_dir():
            shutil.rmtree(dest)
        else:
            dest.unlink()
    try:
        os.rename(tmp, dest)
    except OSError:
        if not complete(dest):
            raise
