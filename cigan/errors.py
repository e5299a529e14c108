"""User-facing errors.

Everything a user can get wrong (a file, a field, a value) raises `CiganError` with a message that names the
problem, expected vs got. The CLI prints the message and exits with status 2 instead of a traceback.
"""


class CiganError(Exception):
    """A problem with the user's input, stated so that the user can fix it."""
