"""The one error class of pnmpc_core."""


class PnmpcError(Exception):
    """Anything pnmpc_core rejects: a bad config, a bad argument, a singular state.

    The message always names the thing that is wrong (file and key for configs).
    """
