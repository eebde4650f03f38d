"""Exception types of flexitraj.

Two families only:

* :class:`ProblemError` -- the user's input is wrong (a file, a table, a field).
  The command line prints it on one line and exits with code 2.
* :class:`SolverError` -- a numerical procedure (optimizer, simulator) failed.
  The command line prints its status and exits with code 3.
"""
from __future__ import annotations


def printable(text: object) -> str:
    """``str(text)`` with every non-printable character escaped (``\\n``, ``\\x00``, ...).

    Messages are one line: a line break (or any other control or separator
    character, see :meth:`str.isprintable`) in a path or value is shown escaped,
    as in a Python literal. Printable text (including non-ASCII) is kept as is.
    """
    text = str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


class FlexitrajError(Exception):
    """Base class of every error raised on purpose by flexitraj."""


class ProblemError(FlexitrajError, ValueError):
    """An invalid robot or problem description.

    Parameters
    ----------
    message : str
        What was expected, e.g. ``"expected a positive number, got -1.0"``.
    file : str, optional
        The file in which the error was found.
    table : str, optional
        The TOML table, e.g. ``"robot.joints[3]"`` or ``"task"``.
    field : str, optional
        The offending key inside that table.

    The attributes keep these values as given; ``str(error)`` is the one-line
    ``FILE: table.field: reason`` with non-printable characters escaped
    (see :func:`printable`).
    """

    def __init__(self, message: str, *, file: str | None = None,
                 table: str | None = None, field: str | None = None):
        self.file = file
        self.table = table
        self.field = field
        self.reason = message
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file:
            where.append(printable(self.file))
        loc = ".".join(printable(x) for x in (self.table, self.field) if x)
        if loc:
            where.append(loc)
        reason = printable(self.reason)
        prefix = ": ".join(where)
        return f"{prefix}: {reason}" if prefix else reason

    def with_file(self, file: str) -> "ProblemError":
        """Return a copy of this error that names ``file`` (if none was named)."""
        if self.file:
            return self
        return ProblemError(self.reason, file=file, table=self.table, field=self.field)


class ProblemWarning(UserWarning):
    """A valid but suspicious description (e.g. a spring given to a rigid joint): the
    message is ``FILE: table.field: reason``, as a :class:`ProblemError`'s. The command
    line prints it on one line (``flexitraj: warning: ...``) and goes on."""


class SolverError(FlexitrajError, RuntimeError):
    """A numerical procedure failed.

    Parameters
    ----------
    message : str
        Human-readable description.
    status : str
        The solver's own status (e.g. IPOPT's ``return_status``).
    result : object, optional
        Whatever partial result was computed (kept as diagnostics).
    """

    def __init__(self, message: str, *, status: str = "failed", result=None):
        self.status = status
        self.result = result
        super().__init__(f"{message} (status: {status})")


#: exit codes of the ``flexitraj`` command (DESIGN §4): done; bad input (one line naming
#: the file and field, nothing written); a solver or simulation failure (with its
#: status); interrupted (Ctrl-C)
EXIT_OK, EXIT_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130
