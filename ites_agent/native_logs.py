"""Keep the C++ engines' log lines (MediaPipe, TensorFlow Lite, absl) off the user's terminal.

Why at the level of file descriptor 2: MediaPipe 0.10's graphs log through absl from their own
threads straight to fd 2, ignoring GLOG_minloglevel; Python's `sys.stderr` never sees them.

Two uses:
- `filter_native_stderr()` (the plain commands): fd 2 goes through a thread that drops the
  known-noise lines and forwards everything else, so `ites encode`'s summary stays readable.
  At exit fd 2 is given back and the thread drains the pipe first, so no line (and no
  terminal-restoring escape code) is lost in a pipe nobody reads any more.
- `native_logs_to(path)` (while the Textual app runs): fd 2 is the session's `native.log`, and
  `sys.__stderr__`, the stream Textual draws on, is a private copy of the terminal. Nothing a
  native library prints can paint over the screen, and Textual's own shutdown writes its
  restoring codes straight to the terminal.
"""

from __future__ import annotations

import atexit
import logging
import os
import re
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

NOISE = re.compile(
    rb"^(?:[IWE]\d{4} [\d:.]+\s+\d+ \S+\.cc:\d+\]"
    rb"|WARNING: All log messages before absl::InitializeLog\(\) is called"
    rb"|INFO: Created TensorFlow Lite XNNPACK delegate"
    rb"|\[libprotobuf WARNING)"
)

NATIVE_LOG = "native.log"
"""The session file that native log lines go to while the app runs."""

_real_fd: int | None = None
"""The terminal's stderr (a duplicate) once `filter_native_stderr` has taken fd 2."""
_pump: threading.Thread | None = None


def filter_native_stderr() -> None:
    """Route fd 2 through the noise filter (once per process; no-op where fds are missing)."""
    global _real_fd, _pump
    if _real_fd is not None:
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

    _real_fd = real
    _pump = threading.Thread(target=pump, name="native-stderr-filter", daemon=True)
    _pump.start()
    atexit.register(restore_stderr)


def restore_stderr(wait_s: float = 2.0) -> None:
    """Give fd 2 back to the terminal and let the filter forward what is still in its pipe
    (the daemon thread would otherwise be stopped with it unread). At exit, and by a process
    that leaves with `os._exit`, which runs no exit handlers."""
    global _real_fd
    if _real_fd is None:
        return
    try:
        sys.__stderr__.flush()
        os.dup2(_real_fd, 2)  # the pipe's last writer closes: the filter reads its end
    except (OSError, ValueError, AttributeError):
        return
    if _pump is not None:
        _pump.join(wait_s)
    _real_fd = None


def is_filter_thread(thread: threading.Thread) -> bool:
    """Whether `thread` is the filter's own (it runs as long as the process does)."""
    return thread is _pump


@contextmanager
def native_logs_to(path: str | Path) -> Iterator[None]:
    """While the block runs: what native code writes to fd 2 goes to `path` (appended), and
    `sys.__stderr__` / `sys.stderr` write to the terminal through a private descriptor.

    Python's log handlers that wrote to the terminal write to `path` too for the time (a
    warning line would otherwise land on the app's screen). Everything is put back on exit.
    A process without a usable fd 2 runs the block unchanged.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        log_fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
    except OSError:
        yield
        return
    try:
        saved_fd = os.dup(2)
        terminal_fd = os.dup(_real_fd if _real_fd is not None else 2)
    except OSError:
        os.close(log_fd)
        yield
        return
    old_dunder, old_stderr = sys.__stderr__, sys.stderr
    for stream in (old_dunder, old_stderr):
        try:
            stream.flush()
        except (AttributeError, ValueError, OSError):
            pass
    terminal = os.fdopen(terminal_fd, "w", encoding="utf-8", errors="replace")
    log_file = os.fdopen(os.dup(log_fd), "w", buffering=1, encoding="utf-8", errors="replace")
    handlers = [h for h in logging.getLogger().handlers + logging.getLogger("ites_agent").handlers
                if isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler)
                and h.stream in (old_dunder, old_stderr)]
    os.dup2(log_fd, 2)
    os.close(log_fd)
    sys.__stderr__ = sys.stderr = terminal
    for handler in handlers:
        handler.setStream(log_file)
    try:
        yield
    finally:
        for handler in handlers:
            handler.setStream(old_stderr)
        try:
            terminal.flush()
        except (ValueError, OSError):
            pass
        sys.__stderr__, sys.stderr = old_dunder, old_stderr
        os.dup2(saved_fd, 2)
        os.close(saved_fd)
        terminal.close()
        log_file.close()
