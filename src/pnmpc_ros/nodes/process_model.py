"""The process model node (Fig. 2B): the nominal model beside the plant, y_m and the bias d.

y_m(k+1) goes out as soon as the command of sample k is in, a sample ahead of the measurement it
predicts: the controller forms d(k+1) itself from it and never waits on this node after a
measurement. d(k) = y(k) - y_m(k) (eq 12) follows here once y(k) arrives, for everyone else.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from sensor_msgs.msg import JointState

from pnmpc_core.model import RobotModel
from pnmpc_core.process_model import ProcessModel, bias

from ..wiring import messages as m
from ..wiring import topology as topo
from ..wiring.authority import Unauthorised
from .base import HISTORY, PublisherFactory, StampedStore, StateLogic, SuiteNode


class ProcessModelLogic(StateLogic):
    """The nominal model driven by the plant's input: y_m a sample ahead, and d."""

    def __init__(self, model: RobotModel, Ts: float, mode: str, pub: PublisherFactory, *, servo: bool = False) -> None:
        super().__init__(model.layout, mode, m.stamp_ns(Ts))
        self.servo = servo
        self.model = model
        self.cmd = StampedStore()
        self.p_out = pub(topo.MODEL_OUTPUT)
        self.p_bias = pub(topo.BIAS)
        self.process = ProcessModel(model, Ts)
        self.y_m: OrderedDict[int, tuple[np.ndarray, bytes]] = OrderedDict()  # by the stamp predicted
        self.predicted_ns = -1  # the newest sample whose successor has been predicted
        self.tau = np.zeros(self.layout.n_v)  # the last valid command

    def handlers(self) -> list[tuple[topo.Topic, Callable[[Any], None]]]:
        # split mode: what the servo applied, published by the plant itself
        topic = topo.SERVO_COMMAND if self.servo else topo.COMMAND
        parse = partial(self._parse_command, topic=topic)
        take = self.stored(topic, self.cmd, parse, decode=partial(self._decode_command, topic=topic))
        return [*super().handlers(), (topic, take)]

    def _parse_command(self, msg: JointState | bytes, topic: topo.Topic = topo.COMMAND) -> np.ndarray:
        """tau from a command (or its bytes) its rightful publisher signed (the controller's;
        split mode: the servo's, in the plant); Unauthorised for any other."""
        return self._decode_command(msg, topic)[1]

    def _decode_command(self, msg: JointState | bytes, topic: topo.Topic = topo.COMMAND) -> tuple[int, np.ndarray]:
        sent = m.sent_command(self.layout, msg)
        refused = self.unauthorised(sent, topic)
        if refused is not None:
            raise Unauthorised(*refused)
        return sent.ns, m.parse_sent_command(self.layout, sent)

    def step(self) -> None:
        self._predict()
        self._compare()

    def _predict(self) -> None:
        """y_m(k+1) from the state and the command of sample k, as soon as both are in."""
        ready = [k for k in self.js.stamps_newest_first() if k > self.predicted_ns and self.odom.get(k) is not None]
        if not ready:
            return
        if self.mode == "lockstep":  # every sample, in order, as far as the commands go
            for k in reversed(ready):
                if self.cmd.get(k) is None:
                    return
                self._publish_prediction(k, k)
            return
        k_ready = next((k for k in ready if self.cmd.get(k) is not None), None)
        if k_ready is not None:
            self._publish_prediction(k_ready, k_ready)

    def _publish_prediction(self, k: int, cmd_ns: int | None) -> None:
        """y_m(k + 1) under the command stamped ``cmd_ns`` (None: the last one, held)."""
        q, v = self.state(k)
        if cmd_ns is not None:
            self.tau = self.cmd.parsed(cmd_ns)  # validated on arrival; the plant refuses what it refuses
        tau = self.tau
        y_m = self.process.output(*self.process.predict(q, v, tau))
        n, ns = self.layout.n_task, k + self.Ts_ns
        msg = m.task_vector_cdr(self.layout, ns, y_m[:n], y_m[n:])
        self.y_m[ns] = (y_m, msg)
        while len(self.y_m) > HISTORY:
            self.y_m.popitem(last=False)
        self.predicted_ns = max(self.predicted_ns, k)
        self.p_out.publish(msg)

    def _compare(self) -> None:
        """d(k) = y(k) - y_m(k) once y(k) is in; empty when no sample came before it."""
        ns = self.newest_complete(self.js, self.odom)
        if ns is None:
            return
        prev = ns - self.Ts_ns
        has_prev = self.js.get(prev) is not None and self.odom.get(prev) is not None
        if ns not in self.y_m and has_prev:
            if self.mode == "lockstep" or self.servo:
                # y_m(k) waits for the command of sample k - 1. In split mode the servo applies a
                # command at every tick: one not in yet is late on the wire, not held by the plant,
                # and a y_m under the one before would feed the controller a false bias.
                return
            # Full-rate realtime: that command missed its deadline, so the plant held the newest one before.
            self._publish_prediction(prev, self.cmd.newest_at_or_before(prev - 1))
        q, v = self.state(ns)
        n = self.layout.n_task
        if ns in self.y_m:
            y_m, out = self.y_m[ns]
            d = bias(self.model, self.process.output(q, v), y_m)
            b = m.task_vector_cdr(self.layout, ns, d[:n], d[n:])
            self.p_bias.publish(b)
        else:  # the first sample: nothing predicted it
            out = b = m.task_vector_cdr(self.layout, ns, None, None)
            self.p_out.publish(out)
            self.p_bias.publish(b)
        self._outputs = [(self.p_out, out), (self.p_bias, b)]  # what a re-sent sample re-sends
        self.done_ns = ns


class ProcessModelNode(SuiteNode):
    """The rclpy adapter of :class:`ProcessModelLogic`."""

    def __init__(self) -> None:
        super().__init__(topo.PROCESS)
        self.wire(ProcessModelLogic(self.model, self.Ts, self.mode, self.pub, servo=self.params["servo"]))
        self.start_stepping()
