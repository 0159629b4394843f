"""What a perception daemon returns for one skill parameter: a value, or why there is none.

Why a module of its own: every daemon (`daemons`, `laterality`) returns it and the pipeline
caches it; none of them should import another daemon to name the type.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class ParamValue:
    """A skill parameter's value, or None with the reason it could not be obtained."""

    value: Any
    reason: str | None = None
    coordinate_system: str | None = None
    extra: dict[str, Any] | None = None
    """Small JSON-friendly facts that ride along (grasp family and confidence, fit residuals)."""
