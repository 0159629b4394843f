"""ITES Agent: teach a household robot a manipulation by showing it once and talking it through.

The package follows the data flow capture -> perception -> speech/language -> dialogue ->
task model; importing it imports no engine (MediaPipe, whisper, Azure), so the command line
starts fast and a missing optional engine only matters when it is chosen.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ites-agent")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+source"

__all__ = ["__version__"]
