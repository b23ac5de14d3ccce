"""The reference generator node: eq 23 (or hold, step) in windows sent ahead.

A window goes out every ``window_every`` samples, a block ahead of its first sample, and holds
``lookahead`` points: enough for the controller's horizon from any sample of its block, and (by
default) for one more block in case the next window is late. The node follows /clock, so it
costs the loop nothing per sample.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any

import numpy as np
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from pnmpc_core.model import TaskLayout, initial_task_pose
from pnmpc_core.reference import Reference, make_reference

from ..wiring import messages as m
from ..wiring import topology as topo
from .base import PublisherFactory, SampleLogic, SuiteNode

#: Windows kept to be sent again when the plant re-sends a sample.
WINDOWS_KEPT = 4


class ReferenceLogic(SampleLogic):
    """Windows of the reference, one point per sample, driven by /clock."""

    def __init__(
        self, layout: TaskLayout, reference: Reference, Ts_ns: int, every: int, lookahead: int, pub: PublisherFactory
    ) -> None:
        super().__init__(layout, "lockstep", Ts_ns)  # the same in both modes: it follows /clock
        self.reference = reference
        self.every = every
        self.lookahead = lookahead
        self.p_ref = pub(topo.REFERENCE_TOPIC)
        self.next_start = 0  # stamp of the next window to send
        self.last_clock = -1
        self.gap = 0  # the widest interval between two /clock messages so far
        self._sent: OrderedDict[int, JointTrajectory] = OrderedDict()  # the last windows, by start

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        return [(topo.CLOCK_TOPIC, self.guarded(topo.CLOCK_TOPIC, self.on_clock))]

    def on_clock(self, msg: Clock) -> None:
        """Windows up to a block ahead of /clock. A negative stamp, or one further ahead of the
        last than ``max_ahead_samples``, is refused: nothing a /clock holds makes this node do
        more than a block's worth of windows at once."""
        ns = m.from_stamp(msg.clock)
        if ns < 0:
            self.rejections.refuse(topo.CLOCK_TOPIC.name, "malformed", f"negative stamp {ns} ns")
            return
        # In realtime also ahead of where the wall clock says sim time is: a generator starved for
        # longer than max_ahead_samples must take the /clock that comes after its gap.
        anchor = max(self.last_clock, self.wall_anchor_ns())
        if self.last_clock >= 0 and ns > anchor + self.max_ahead_ns:
            detail = f"{ns * 1e-9:.4f} s, more than {self.max_ahead_ns * 1e-9:g} s after {anchor * 1e-9:.4f} s"
            self.rejections.refuse(topo.CLOCK_TOPIC.name, "future", detail)
            return
        if ns < self.last_clock:
            # Time does not go back: a stale /clock is refused. (A bag replayed with --loop restarts
            # its time: restart the reference generator with it.)
            detail = f"{ns * 1e-9:.4f} s after {self.last_clock * 1e-9:.4f} s"
            self.rejections.refuse(topo.CLOCK_TOPIC.name, "stale", detail)
            return
        if ns == self.last_clock:
            # The plant re-sends a sample nobody answered (a late joiner): the window it needs
            # goes out again, as every node re-sends its outputs for a repeated sample.
            start = ns - ns % (self.every * self.Ts_ns)
            if start in self._sent:
                self.p_ref.publish(self._sent[start])
            return
        if self.last_clock >= 0:
            # Bounded by half of max_ahead_samples: a jump after a gap makes no burst of windows,
            # and a window sent a block plus the gap ahead of /clock stays within what the
            # controller takes. Bounded by all of it, one lost /clock (best effort) once made the
            # windows start 0.12 s ahead, the controller refused one as "future", and the lockstep
            # loop stalled for want of it (CI, test_bad_messages_over_dds_change_nothing_in_lockstep).
            self.gap = max(self.gap, min(ns - self.last_clock, self.max_ahead_ns // 2))
        self.last_clock = ns
        self.note_taken(ns)
        self.step()

    def window(self, start_ns: int) -> JointTrajectory:
        # Times from integer stamps: a sample's point is the same float whichever window holds it.
        t = (start_ns + self.Ts_ns * np.arange(self.lookahead)) * 1e-9
        mu, mud, mudd = self.reference.sample(t)
        return m.reference_msg(self.layout, start_ns, self.Ts_ns, mu, mud, mudd)

    def step(self) -> None:
        """Every window whose block starts within a block (and one /clock interval) of now."""
        block = self.every * self.Ts_ns
        if self.last_clock < 0:
            return
        # Joined late, or /clock jumped: the block now under way first, never the blocks gone by.
        self.next_start = max(self.next_start, self.last_clock - self.last_clock % block)
        while self.last_clock >= 0 and self.next_start <= self.last_clock + block + self.gap:
            msg = self.window(self.next_start)
            self.p_ref.publish(msg)
            self._sent[self.next_start] = msg
            while len(self._sent) > WINDOWS_KEPT:
                self._sent.popitem(last=False)
            self.done_ns = self.next_start
            self.next_start += block


class ReferenceGenerator(SuiteNode):
    """The rclpy adapter of :class:`ReferenceLogic`."""

    def __init__(self) -> None:
        super().__init__(topo.REFERENCE)
        reference = make_reference(self.ctl_settings.reference, self.layout, initial_task_pose(self.model))
        logic = ReferenceLogic(
            self.layout, reference, self.Ts_ns, self.params["window_every"], self.params["lookahead"], self.pub
        )
        logic.follows_wall = self.mode == "realtime"  # its /clock runs with the wall clock then
        self.wire(logic)
