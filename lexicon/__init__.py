"""Swedish pronunciation lexicon files and the one locator for them.

Nothing outside this package knows where the lexicon files live: ask :func:`lexicon_file`.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def lexicon_file(name: str) -> Path:
    """Return the path of the shipped lexicon file ``name``."""
    path = resources.files(__name__) / name
    if not path.is_file():
        raise FileNotFoundError(f"no lexicon file named {name!r} in the lexicon package")
    return Path(str(path))
