"""The one error type the front end raises for bad input.

Every problem with a user's files (a log, a rig file, a config override, an
estimate) is reported as a :class:`RelnavError` whose message is a single
line ``FILE:LINE: problem`` so that editors and CI logs can jump to it, and
so that the command line can print it verbatim after ``relnav:``.
"""

from __future__ import annotations

import os

__all__ = ["RelnavError"]


class RelnavError(Exception):
    """Bad input, located in a file (and a line of it, when known).

    Args:
        problem: what is wrong, one sentence, no trailing period needed.
        path: the file (or folder) the problem is in; ``None`` when the
            problem is not about one file.
        line: 1-based line number in ``path`` (a CSV header is line 1);
            ``None`` when the problem is about the whole file.

    ``str(error)`` is ``"path:line: problem"``, ``"path: problem"`` or
    ``"problem"``, always on one line (newlines in the parts are replaced by
    spaces, so a message can be printed as one line of a log).
    """

    def __init__(
        self,
        problem: str,
        path: str | os.PathLike[str] | None = None,
        line: int | None = None,
    ) -> None:
        self.problem = _one_line(str(problem))
        self.path = None if path is None else os.fspath(path)
        self.line = line
        super().__init__(self.message)

    @property
    def message(self) -> str:
        """The one-line message ``FILE:LINE: problem``."""
        if self.path is None:
            return self.problem
        where = self.path if self.line is None else f"{self.path}:{self.line}"
        return f"{_one_line(where)}: {self.problem}"

    def __str__(self) -> str:
        return self.message


def _one_line(text: str) -> str:
    return " ".join(text.split()) if ("\n" in text or "\r" in text) else text
