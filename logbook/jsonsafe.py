"""JSON text for log messages: strict JSON (no NaN), with a safe fallback for odd values.

Foxglove parses message payloads as strict JSON, so NaN and infinity become ``null``.
Values JSON does not know (numpy scalars and arrays, dataclasses, sets, objects) are
converted by :func:`to_jsonable`; anything else becomes its (truncated) ``repr``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from enum import Enum
from pathlib import PurePath
from typing import Any

import numpy as np

#: Arrays with more elements than this are summarised (shape, dtype, min, max), not listed.
MAX_ARRAY_ITEMS = 64
#: Longest repr kept for values JSON cannot represent.
MAX_REPR_CHARS = 300
MAX_DEPTH = 8


def dumps(payload: Mapping[str, Any]) -> bytes:
    """Compact strict JSON bytes; falls back to :func:`to_jsonable` for odd values."""
    try:
        text = json.dumps(payload, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError):
        text = json.dumps(to_jsonable(payload), separators=(",", ":"), allow_nan=False)
    return text.encode("utf-8")


def to_jsonable(value: Any, depth: int = 0) -> Any:
    """A JSON-safe copy of ``value`` (non-finite floats -> None, repr as the last resort)."""
    if value is None or isinstance(value, bool | str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if depth >= MAX_DEPTH:
        return _repr(value)
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v, depth + 1) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        items = sorted(value, key=repr) if isinstance(value, set | frozenset) else value
        return [to_jsonable(v, depth + 1) for v in items]
    if isinstance(value, np.generic):
        return to_jsonable(value.item(), depth + 1)
    if isinstance(value, np.ndarray):
        return _array(value, depth)
    if isinstance(value, Enum):
        return to_jsonable(value.value, depth + 1)
    if isinstance(value, PurePath):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        # Field by field, not dataclasses.asdict: asdict deep-copies (frames carry images).
        return {
            f.name: to_jsonable(getattr(value, f.name), depth + 1)
            for f in dataclasses.fields(value)
        }
    return _repr(value)


def _array(a: np.ndarray[Any, Any], depth: int) -> Any:
    if a.size <= MAX_ARRAY_ITEMS:
        return to_jsonable(a.tolist(), depth + 1)
    summary: dict[str, Any] = {"ndarray": list(a.shape), "dtype": str(a.dtype)}
    if np.issubdtype(a.dtype, np.number) and a.size:
        finite = a[np.isfinite(a)] if np.issubdtype(a.dtype, np.floating) else a
        if finite.size:
            summary["min"] = to_jsonable(finite.min().item())
            summary["max"] = to_jsonable(finite.max().item())
    return summary


def _repr(value: Any) -> str:
    text = repr(value)
    if len(text) > MAX_REPR_CHARS:
        text = text[: MAX_REPR_CHARS - 3] + "..."
    return text
