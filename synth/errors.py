"""The project's one exception tree.

Every problem with the user's input (text, files, options) raises an :class:`IntraoralError` whose
message is one line naming what is wrong and where (text position, ``file:line:column``, phone symbol,
parameter). The CLI prints that line and exits with status 2; anything else is an internal fault
(exit status 1).
"""


class IntraoralError(Exception):
    """Bad input: the message is the one line shown to the user."""


class MissingDependencyError(IntraoralError):
    """A system library or package the requested feature needs is not installed."""


def located(path, line: int | None = None, column: int | None = None) -> str:
    """Format a ``file:line:column`` location prefix (line and column 1-based)."""
    where = str(path)
    if line is not None:
        where += f":{line}"
        if column is not None:
            where += f":{column}"
    return where
