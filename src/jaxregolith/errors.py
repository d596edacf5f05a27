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
    """Input outside what jaxregolith accepts; the message says what was wrong and what to do.

    A range error also carries what its message says as data, so that a caller (the command
    line) can name the option the user typed instead of the library's parameter name without
    parsing the text: ``parameter`` (the library's name), ``value`` (as shown, e.g. in
    degrees), ``valid_range`` (e.g. ``"[1, 45] deg"``) and ``hint`` (what the range means, or
    None).
    """

    def __init__(self, message: str, *, parameter: str | None = None, value=None,
                 valid_range: str | None = None, hint: str | None = None):
        super().__init__(message)
        self.parameter = parameter
        self.value = value
        self.valid_range = valid_range
        self.hint = hint
