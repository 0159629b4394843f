"""Keep the C++ engines' log lines (MediaPipe, TensorFlow Lite, absl) off the user's stderr.

Why a filter on file descriptor 2: MediaPipe 0.10's graphs log through absl from their own
threads straight to fd 2, ignoring GLOG_minloglevel, and a dozen `W0000 ...` lines between the
progress lines make `ites encode`'s summary unreadable. Python's own `sys.stderr` keeps the
real stderr; only what native code writes to fd 2 passes through a thread that drops the
known-noise lines and forwards everything else unchanged.
"""

from __future__ import annotations

import os
import re
import sys
import threading

NOISE = re.compile(
    rb"^(?:[IW]\d{4} [\d:.]+\s+\d+ \S+\.cc:\d+\]"
    rb"|WARNING: All log messages before absl::InitializeLog\(\) is called"
    rb"|INFO: Created TensorFlow Lite XNNPACK delegate"
    rb"|\[libprotobuf WARNING)"
)

_installed = False


def filter_native_stderr() -> None:
    """Route fd 2 through the noise filter (once per process; no-op where fds are missing)."""
    global _installed
    if _installed:
        return
    try:
        real = os.dup(2)
        read_end, write_end = os.pipe()
        os.dup2(write_end, 2)
        os.close(write_end)
    except OSError:
        return
    sys.stderr.flush()
    sys.stderr = os.fdopen(os.dup(real), "w", buffering=1, encoding="utf-8", errors="replace")

    def pump() -> None:
        with os.fdopen(read_end, "rb", buffering=0) as pipe:
            pending = b""
            while True:
                chunk = pipe.read(65536)
                if not chunk:
                    break
                pending += chunk
                *lines, pending = pending.split(b"\n")
                out = b"".join(line + b"\n" for line in lines if not NOISE.match(line))
                if out:
                    os.write(real, out)
            if pending and not NOISE.match(pending):
                os.write(real, pending)

    threading.Thread(target=pump, name="native-stderr-filter", daemon=True).start()
    _installed = True
