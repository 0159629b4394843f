"""SHA-256 of a file's content: the one way the project fingerprints a file.

Why its own module: the batch's job keys, the MiniLM export's marker and others hash files,
and a file read whole into memory would cost gigabytes for model weights; this reads 1 MiB at
a time, and one copy keeps every fingerprint comparable.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

CHUNK = 1 << 20
"""Bytes read at a time."""


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of the file at `path`, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(CHUNK):
            digest.update(chunk)
    return digest.hexdigest()
