"""Questions to the ROS graph that more than one node asks."""

from __future__ import annotations

from collections.abc import Iterable

from rclpy.node import Node


def subscribed_by(node: Node, subscriber: str, topics: Iterable[str]) -> bool:
    """Has the node named ``subscriber`` subscribed to every one of ``topics``, as ``node`` sees it?"""
    return all(any(i.node_name == subscriber for i in node.get_subscriptions_info_by_topic(t)) for t in topics)
