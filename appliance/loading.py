"""Classes named in a table and imported only when asked for (a missing library breaks one kind)."""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any


def load_class(table: Mapping[str, tuple[str, str]], kind: str) -> Any:
    """Import the (module, class) that `table[kind]` names and return the class."""
    module_name, class_name = table[kind]
    return getattr(importlib.import_module(module_name), class_name)
