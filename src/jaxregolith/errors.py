"""The one exception class for input a user got wrong.

:class:`InputError` is raised wherever jaxregolith checks what it was given -- a parameter out
of its range, a malformed file, an unknown preset, a bad option -- with a message that names
the parameter (or file and key), the value and what is allowed. It subclasses ``ValueError``,
so ``except ValueError`` in a user's code keeps working.

The command line prints an ``InputError`` as one line and exits with status 2; any other
exception is a bug, and keeps its traceback (exit status 1).
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """Input outside what jaxregolith accepts; the message says what was wrong and what to do."""
