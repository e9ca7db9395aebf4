"""The one helper every config component uses to declare a documented field."""
from __future__ import annotations

from dataclasses import field


def option(default, help: str, **meta):
    """A dataclass field with ``default`` and ``metadata["help"]`` (``choices=(...)`` restricts its values)."""
    return field(default=default, metadata={"help": help, **meta})
