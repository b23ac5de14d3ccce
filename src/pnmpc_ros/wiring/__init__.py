"""How the suite is wired together: the topology (every node, topic, type, rate and QoS), the
conversions between the core's arrays and standard messages, the graph questions nodes ask, and
a recorded run turned back into arrays. ``python -m pnmpc_ros.wiring.docs`` renders the topology
and the parameter schemas as docs/topics.md and docs/parameters.md."""
