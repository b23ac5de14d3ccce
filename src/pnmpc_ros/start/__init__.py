"""The start script of the suite (``pnmpc start``, ``scripts/start.py``, ``python -m pnmpc_ros.start``)
and its monitor, the script's own node in the graph."""

from .script import main

__all__ = ["main"]
