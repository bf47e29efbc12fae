"""Where the checkout's shipped files are (`models/`): one definition, without dependencies, as
the framework-free policy export imports it."""

from __future__ import annotations

import os
from pathlib import Path

CHECKOUT = Path(__file__).resolve().parents[1]
MODELS = CHECKOUT / "models"
SHARED_DATA = CHECKOUT.parent / "shared" / "data"
"""The reference data beside the checkout (`../shared/data`: motion capture, force plates, IK),
read in place by the tests; commands take these files as arguments."""
RECIPE_FILE = "recipe.json"  # a recipe's record in its run folder (mjxfoot.rl.recipe)


def in_checkout(path: str | os.PathLike) -> Path:
    """`path`, or, where it is relative and not found from the working directory, the same
    path in the checkout: the shipped clips and policies (models/...) load from anywhere (a
    notebook, another folder)."""
    path = Path(path)
    if not path.exists() and not path.is_absolute() and (CHECKOUT / path).exists():
        return CHECKOUT / path
    return path


def make_dir(path: str | os.PathLike, flag: str) -> Path:
    """Create the folder `flag` names (with its parents), or say in one line why it cannot be:
    a parent that is a file, a read-only or virtual file system, no permission."""
    from mjxfoot.errors import MjxfootError

    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / ".mjxfoot-write-probe"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        why = e.strerror or type(e).__name__
        raise MjxfootError(f"{flag} {path}: cannot write there ({why}"
                           f"{': ' + str(e.filename) if e.filename else ''}); choose a folder "
                           "you can write to") from e
    return path
