"""Errors for bad user input: the CLI prints them as one line and exits with code 2."""


class InputError(ValueError):
    """A file, value or setting given by the user is wrong; the message says how to fix
    it."""


class MissingInputError(InputError, FileNotFoundError):
    """A file or folder the user named does not exist."""
