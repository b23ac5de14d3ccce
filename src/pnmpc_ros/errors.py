"""The one error class of pnmpc_ros."""


class SuiteError(Exception):
    """A bad argument, a message that cannot be used, an output that cannot be written."""
