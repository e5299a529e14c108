"""User-facing errors.

Everything a user can get wrong (a file, a field, a value) raises `CiganError` with a message that names the
problem, expected vs got. The CLI prints the message and exits with status 2 instead of a traceback (status 3
for `TrainingDiverged`).
"""


class CiganError(Exception):
    """A problem with the user's input, stated so that the user can fix it."""


class TrainingDiverged(CiganError):
    """Training stopped because a loss or a weight became non-finite (NaN or inf). The CLI exits with status 3."""

    exit_code = 3

    def __init__(self, message: str, iteration: int) -> None:
        super().__init__(message)
        self.iteration = iteration
