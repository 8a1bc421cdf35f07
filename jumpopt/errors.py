"""Errors that reach the user as one line (the CLI prints them and exits with code 2)."""


class JumpoptError(Exception):
    """A user-facing error: its message is one line naming the field or file and what was expected."""


class ConfigError(JumpoptError, ValueError):
    """A config file, a field of it, or an override is wrong."""


class RunDirError(JumpoptError):
    """A run directory cannot be used as asked (another config, missing checkpoint, ...)."""
