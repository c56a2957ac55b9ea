"""The errors that mean "the input cannot be used" (as opposed to a bug or a failed run).

Every check of user input (scenario, calibration and parameter files, particle files,
templates, meshes, checkpoints, command-line options) raises a subclass of
:class:`InputError` whose message names the file (and line, key or row), says what is
wrong and what is allowed.  ``demrun`` prints the message without a traceback and exits
with status 2 (see ``demrun --help``).
"""

from __future__ import annotations


class InputError(ValueError):
    """An input cannot be used; the message names where and says how to fix it."""


#: exit statuses of ``demrun`` (also in ``demrun --help`` and the README)
EXIT_OK = 0
EXIT_FAILED = 1  # a run or a batch did not complete (see its results file), or a bug
EXIT_BAD_INPUT = 2  # refused before anything ran: the message names the input and the fix
EXIT_BLEW_UP = 3  # stopped by the numerical monitor (state and series kept)
EXIT_INTERRUPTED = 130  # Ctrl-C or SIGTERM (state, series and a checkpoint kept)
