"""Turn upstream result objects (pydantic, dataclasses, sets) into JSON-ready data."""

from __future__ import annotations

import dataclasses
from typing import Any


def to_jsonable(obj: Any) -> Any:
    """A JSON-ready copy of pydantic models, dataclasses, mappings, sets and sequences."""
    if obj is None or isinstance(obj, (str, int, float, bool)):
        return obj
    if hasattr(obj, "model_dump"):
        return to_jsonable(obj.model_dump(mode="json"))
    for name in ("to_json", "as_dict", "to_dict"):
        method = getattr(obj, name, None)
        if callable(method):
            return to_jsonable(method())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (set, frozenset)):
        return sorted(to_jsonable(v) for v in obj)
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if hasattr(obj, "value") and hasattr(obj, "name"):  # enums
        return to_jsonable(obj.value)
    return str(obj)
