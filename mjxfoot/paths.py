"""Where the checkout's shipped files are (`models/`): one definition, without dependencies, as
the framework-free policy export imports it."""

from __future__ import annotations

import os
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1]
MODELS = CHECKOUT / "models"


def in_checkout(path: str | os.PathLike) -> Path:
    """`path`, or, where it is relative and not found from the working directory, the same
    path in the checkout: the shipped clips and policies (models/...) load from anywhere (a
    notebook, another folder)."""
    path = Path(path)
    if not path.exists() and not path.is_absolute() and (CHECKOUT / path).exists():
        return CHECKOUT / path
    return path
