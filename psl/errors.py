"""The one error :mod:`psl` raises on purpose about files."""

from __future__ import annotations


class ModelFormatError(ValueError):
    """A saved PSL library is corrupt, truncated, of another version or
    wrongly typed.

    ``str(error)`` is one sentence that names the file (or the dict's source)
    and what is wrong with it; ``source`` holds that name.
    """

    def __init__(self, source: str, problem: str):
        super().__init__(f"{source}: {problem}")
        self.source = source
        self.problem = problem
