"""The ``flexitraj`` command: :mod:`~flexitraj.cli.parser` turns arguments into keyword
calls of :mod:`~flexitraj.cli.commands`."""
from flexitraj.cli.parser import main

__all__ = ["main"]
