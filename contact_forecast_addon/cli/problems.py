"""What can go wrong in a batch run, and the exit codes that say so.

A usage error stops the run before any file is touched; a file problem fails one file and the others
go on; a setup problem fails every file alike, so the supervisor stops starting new ones.
"""
from __future__ import annotations

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class UsageError(Exception):
    """Bad arguments: exit 2 before any file is touched."""


class FileProblem(Exception):
    """One file failed for a reason a person can act on; the message says which file, what, and what to do."""


class SetupProblem(FileProblem):
    """The environment fails every file alike (the extension cannot be found or installed)."""
