"""Errors a user can cause and fix, each printed by the command line as one line.

Why a hierarchy of our own: the CLI catches `ItesError` and prints `ites: error: <message>`
without a traceback, while programming errors still surface with one. Every message names the
file (or device, or setting) and what is wrong with it.
"""

from __future__ import annotations

from pathlib import Path


class ItesError(Exception):
    """A problem the user can act on; its message is one line and names what is wrong."""

    exit_code: int = 1


class ConfigError(ItesError):
    """A settings file or variable is malformed."""


class MediaError(ItesError):
    """A video or audio file cannot be used: not media, no frames, no audio track."""

    def __init__(self, path: str | Path, problem: str) -> None:
        super().__init__(f"{path}: {problem}")
        self.path = Path(path)
        self.problem = problem


class SessionError(ItesError):
    """A folder is not a session, or a session file is damaged."""


class StorageError(ItesError):
    """A file cannot be written (disk full, read-only folder); names it. The copy on disk from
    before is kept."""


class SessionBusy(SessionError):
    """Another ites process has the session open; says which."""


class TaskModelError(ItesError):
    """A task model does not follow the contract; the message names the task and the field."""


class ModelFileError(ItesError):
    """A trained model file is missing or corrupt; the message names it and how to rebuild."""


class EngineUnavailable(ItesError):
    """The chosen engine (recognizer, speaker, camera...) cannot run here; says why."""


class DeviceNotFound(ItesError):
    """No camera or microphone of the kind asked for; says what was looked for."""


class NotBuiltYet(ItesError):
    """A command whose engine has not been built yet; exits 2 like a usage error."""

    exit_code = 2
