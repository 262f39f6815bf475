"""The project's error for bad input: a file, key or value that is not what was expected.

Raised with a message that names the file (where there is one), the key or value, and
what was expected, so that the command line can print it as it is, without a traceback.
"""


class InputError(ValueError):
    """Bad user input: a scenario, a data table, an aircraft file or an initial state."""
