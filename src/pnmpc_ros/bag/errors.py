"""The one error class of the bag subpackage."""

from __future__ import annotations

from ..errors import SuiteError


class BagError(SuiteError):
    """A bag that is missing, unreadable, not a rosbag2 MCAP bag, or would be overwritten."""
