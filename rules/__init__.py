"""Swedish rule files (plain text, edited by phoneticians) and the one locator for them.

Nothing outside this package knows where the rule files live: ask :func:`rule_file` for a path or
:func:`read_rule_text` for the text. Files ship inside the package (importlib.resources), so a
non-editable install works.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path


def rule_file(name: str) -> Path:
    """Return the path of the shipped rule file ``name`` (e.g. ``"phones.txt"``)."""
    path = resources.files(__name__) / name
    if not path.is_file():
        raise FileNotFoundError(f"no rule file named {name!r} in the rules package")
    return Path(str(path))


def read_rule_text(name: str) -> str:
    """Return the UTF-8 text of the shipped rule file ``name``."""
    return rule_file(name).read_text(encoding="utf-8")
