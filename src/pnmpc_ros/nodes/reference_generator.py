"""The reference generator node: eq 23 (or hold, step) in windows sent ahead."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from pnmpc_core.errors import PnmpcError
from pnmpc_core.model import initial_task_pose
from pnmpc_core.reference import make_reference

from ..wiring import messages as m
from ..wiring import topology as topo
from .base import SuiteNode


class ReferenceGenerator(SuiteNode):
    """Eq 23 (or hold, step), sent ahead of time as windows of one point per sample.

    A window goes out every ``window_every`` samples, a block ahead of its first sample, and
    holds ``lookahead`` points: enough for the controller's horizon from any sample of its
    block, and (by default) for one more block in case the next window is late. The node
    follows /clock, so it costs the loop nothing per sample.
    """

    def __init__(self) -> None:
        super().__init__(topo.REFERENCE)
        Np = self.ctl_settings.horizon
        self.declare_parameter("window_every", 10, ParameterDescriptor(
            description="samples between two reference windows", read_only=True))  # fmt: skip
        self.every = self.get_parameter("window_every").value
        if not isinstance(self.every, int) or self.every < 1:
            raise PnmpcError(f"parameter window_every: must be an integer >= 1, got {self.every!r}")
        self.declare_parameter("lookahead", 2 * self.every + Np + 1, ParameterDescriptor(
            description="points per window: at least window_every + horizon + 1", read_only=True))  # fmt: skip
        self.lookahead = self.get_parameter("lookahead").value
        if not isinstance(self.lookahead, int) or self.lookahead < self.every + Np + 1:
            raise PnmpcError(f"parameter lookahead: must be an integer >= window_every + horizon + 1 = "
                             f"{self.every + Np + 1}, got {self.lookahead!r}")  # fmt: skip
        self.reference = make_reference(self.ctl_settings.reference, self.layout, initial_task_pose(self.model))
        self.create_subscription(Clock, topo.CLOCK_TOPIC.name, self._on_clock, topo.CLOCK_TOPIC.qos)
        self.p_ref = self.pub(topo.REFERENCE_TOPIC, JointTrajectory)
        self.next_start = 0  # stamp of the next window to send
        self.last_clock = -1
        self.gap = 0  # the interval between the last two /clock messages
        self._sent: OrderedDict[int, JointTrajectory] = OrderedDict()  # the last windows, by start

    def _on_clock(self, msg: Clock) -> None:
        ns = m.from_stamp(msg.clock)
        if ns == self.last_clock:
            # The plant re-sends a sample nobody answered (a late joiner): the window it needs
            # goes out again, as every node re-sends its outputs for a repeated sample.
            start = ns - ns % (self.every * self.Ts_ns)
            if start in self._sent:
                self.p_ref.publish(self._sent[start])
            return
        if ns < self.last_clock:  # time went back (a replay looped): start again from there
            self.next_start = ns - ns % (self.every * self.Ts_ns)
        elif self.last_clock >= 0:
            self.gap = max(self.gap, ns - self.last_clock)
        self.last_clock = ns
        self._step()

    def window(self, start_ns: int) -> JointTrajectory:
        # Times from integer stamps: a sample's point is the same float whichever window holds it.
        t = (start_ns + self.Ts_ns * np.arange(self.lookahead)) * 1e-9
        mu, mud, mudd = self.reference.sample(t)
        return m.reference_msg(self.layout, start_ns, self.Ts_ns, mu, mud, mudd)

    def _step(self) -> None:
        """Every window whose block starts within a block (and one /clock interval) of now."""
        block = self.every * self.Ts_ns
        if self.next_start == 0 and self.last_clock > 0:  # joined late: the block now under way first
            self.next_start = self.last_clock - self.last_clock % block
        while self.last_clock >= 0 and self.next_start <= self.last_clock + block + self.gap:
            msg = self.window(self.next_start)
            self.p_ref.publish(msg)
            self._sent[self.next_start] = msg
            while len(self._sent) > 4:
                self._sent.popitem(last=False)
            self.done_ns = self.next_start
            self.next_start += block
