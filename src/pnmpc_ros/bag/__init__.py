"""rosbag2 bags in MCAP, written and read with the ``mcap`` library (rosbag2 is not on PyPI).

One module per concern, as rosbags splits its own: ``definitions`` (message definitions and type
hashes from the ament index), ``metadata`` (``metadata.yaml``, read with a bound, and the QoS
text), ``writer``, ``scan`` (the file walked record by record, every CRC checked, damage named),
``reader``, ``reindex`` (``pnmpc bag reindex``), ``qos`` (rclpy profiles to and from rosbag2's),
``types`` (message classes by name, and the decoder that skips what does not decode),
``recorder`` and ``player`` (the ``pnmpc record`` and ``pnmpc replay`` commands, rclpy nodes),
``completeness`` (what a bag lacks of what the nodes reported publishing) and ``commands``
(``pnmpc bag info``, ``pnmpc bag reindex`` and ``pnmpc plot``). Importing this package loads no
rclpy.
"""

from .errors import BagError
from .metadata import TopicInfo, check_new_bag_dir, prepare_bag_dir
from .reader import BagMessage, BagReader, BagSummary
from .writer import BagWriter

__all__ = [
    "BagError",
    "BagMessage",
    "BagReader",
    "BagSummary",
    "BagWriter",
    "TopicInfo",
    "check_new_bag_dir",
    "prepare_bag_dir",
]
