"""The one exception type that the CLI turns into ``error: ...`` and exit status 2."""


class UserError(Exception):
    """Bad input from the user: a config value, a missing or corrupt file, an incompatible checkpoint."""
