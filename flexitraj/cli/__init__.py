"""The ``flexitraj`` command: :mod:`~flexitraj.cli.parser` turns arguments into keyword
calls of :mod:`~flexitraj.cli.commands`, which turn the
parsed arguments into keyword calls of the library."""
from flexitraj.cli.parser import main

__all__ = ["main"]
