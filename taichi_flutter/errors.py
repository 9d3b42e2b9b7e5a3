"""Errors that reach the user.

:class:`UserError` is bad input (an option, a file, a value) or an environment that cannot serve the run
(an unwritable output, a locked results file, too little memory): the command line prints its message as
one line and exits with code 2, without a traceback. Every layer raises it from here, so no module needs
the command-line module to say what went wrong.
"""

from __future__ import annotations


class UserError(Exception):
    """Bad input or environment, named in one line (file, field, value): exit code 2, no traceback."""


class RunInterrupted(Exception):
    """SIGINT stopped a command: the message says where it stopped and how to go on (the last checkpoint,
    ``--resume`` / ``--reuse``); the command line prints it as one line and exits with code 130."""
