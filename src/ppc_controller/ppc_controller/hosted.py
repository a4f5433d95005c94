"""The controller node hosted on the plant's executor (the composed graph): callback-driven.

Main entry: :class:`HostedController`, a part of
:class:`~ppc_controller.controller_node.ControllerNode` (it uses the node's inboxes, queues and
the per-state body of its own loop). Also :data:`SLICE_S` and :data:`FINISH_S`, the waits both
ways of running share. docs/NODES.md, "The composed graph".
"""
from __future__ import annotations

import time

from axis_common.hosting import Hosting
from axis_common.node_support import ReadyGate, peers_matched

__all__ = ["HostedController", "SLICE_S", "FINISH_S"]

SLICE_S = 0.05      # longest single wait for a state (then: status, timeouts, /clock)
FINISH_S = 1.0      # after the final status: how long to wait for states still in flight


class HostedController:
    """Callback-driven running of the controller node (a base class of it)."""

    def host(self) -> Hosting:
        """From now on callback-driven, on the executor the plant's loop spins
        (:mod:`axis_common.hosting`): the body of :meth:`run` per state in the ``state``
        callback. A state whose reference has not come yet stays pending (a callback must not
        spin to wait) and is answered in the ``reference`` callback that brings it; the timer
        does what :meth:`run` does between states (final status, timeouts, a vanished plant).
        The end is :meth:`run`'s, its acknowledgement wait left to ``Hosting.conclude``."""
        self.autostart(bool(self.live.values["lifecycle.autostart"]))
        self._last_input = time.monotonic()
        self._started = False
        self._gate = ReadyGate(self, str(self.live.values["wait_for_subscriber"]),
                               (self.diag_pub,), 10.0)
        self._matched_by: float | None = None
        self.hosting = Hosting(self, ((self.state_sub, self._serve),
                                      (self.ref_sub, self._on_reference),
                                      (self.status_sub, self._on_status)),
                               self._tick, SLICE_S, self._acknowledged)
        self.hosting.kick(self._on_reference)  # what was queued before
        return self.hosting

    def _readers_ready(self) -> bool:
        """:meth:`_await_readers` as a question (hosted): asked until it says yes."""
        if not self._gate.ready():
            return False
        now = time.monotonic()
        if self._matched_by is None:
            self._matched_by = now + 1.0
        return now >= self._matched_by or peers_matched(self, (self.cmd_pub, self.diag_pub), ())

    def _serve(self) -> int | None:
        """Hosted: answer the queued states (all whose reference is there)."""
        if not self._started and not self._readers_ready():
            return None  # the first state stays queued: asked again at the next event / tick
        while True:
            if self._pending is None:
                buf = self.state_sub.take()
                if buf is None:
                    break
                values, n = self.state_rows.rows(buf)
                if not self._started:
                    self._adopted_run()
                values, n, newest = self._with_queued(values, n)
                self._pending = [values, n, 0, newest]
            code = self._answer_pending()
            if code is not None or self._pending is not None:
                return code  # ended, or waiting for a reference
            self._last_input = time.monotonic()
            if not self._started:
                self._started = True
                self.get_logger().info("first state received: running")
        return self._check_end()

    def _on_reference(self) -> int | None:
        self._take_references()
        return self._serve() if self._pending is not None else None

    def _on_status(self) -> int | None:
        self._poll_status()
        return self._check_end()

    def _check_end(self) -> int | None:
        """Hosted: the run is over once the final status has come and every state up to it is
        answered (or ``FINISH_S`` after it)."""
        if self.final is None:
            return None
        if self.next_k > self.final[0] or time.monotonic() - self._final_seen > FINISH_S:
            return self._summary()
        return None

    def _tick(self) -> int | None:
        """Hosted, every ``SLICE_S``: what :meth:`run` checks while it waits."""
        self.check_ok()
        if self.state == "finalized":
            return self._summary()
        if self._waiting is not None and self._pending is not None:  # as in _reference
            k, since = self._waiting
            if time.monotonic() - since > self.input_timeout:
                raise self._no_reference(k + self.lead)
            return None
        if len(self.state_sub):  # held back by the start-up gate
            return self._serve()
        return self._summary() if self._idle(self._started, self._last_input) else None
