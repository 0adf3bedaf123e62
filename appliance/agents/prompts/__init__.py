"""The paper's Appendix A prompts (Match and Filter agents) as package text templates."""

from __future__ import annotations

from importlib.resources import files
from string import Template

TEMPLATE_NAMES = ("match", "filter")


def load_template(name: str) -> Template:
    """The `$placeholder` template of one agent prompt (`match` or `filter`)."""
    if name not in TEMPLATE_NAMES:
        raise ValueError(f"no prompt template {name!r}; known: {', '.join(TEMPLATE_NAMES)}")
    text = files(__name__).joinpath(f"{name}.txt").read_text(encoding="utf-8")
    return Template(text)
