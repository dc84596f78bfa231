"""The one exception type for bad user input (scenario files, parameter files, CLI values)."""


class ConfigError(ValueError):
    """Invalid configuration; the message names the source, the field and what was expected.

    CLIs catch it, print its message on one line and exit with status 2.
    """
