"""A node driven by callbacks on a shared executor: the composed graph's controller and reference.

Main entry: :class:`Hosting` (handlers per inbox, a timer for timeouts, the blocking end left to
:meth:`Hosting.conclude`). How the composed graph runs and why nothing may block in a callback:
docs/NODES.md, "The composed graph".
"""
from __future__ import annotations

import time
from typing import Callable, Optional, Sequence

from .node_support import NodeBase, guarded_run
from .transport import Inbox

__all__ = ["Hosting"]

Handler = Callable[[], Optional[int]]


class Hosting:
    """The callback-driven mode of ``node`` (docs/NODES.md, "The composed graph").

    Parameters
    ----------
    node : NodeBase
        Already on the shared executor (:meth:`~axis_common.transport.NodeLoop.share`).
    handlers : sequence of (Inbox, handler)
        Each handler runs after every message its inbox queues (it takes from the inbox).
    tick : handler
        Runs every ``period_s`` (rclpy timer on the node, served by the shared executor).
    conclude : callable
        The blocking part of the node's end (acknowledgements), run by :meth:`conclude`.
    """

    def __init__(self, node: NodeBase, handlers: Sequence[tuple[Inbox, Handler]], tick: Handler,
                 period_s: float, conclude: Callable[[], None]) -> None:
        self.node = node
        self.name = node.get_name()
        self.exit_code: Optional[int] = None
        self.ended_at: Optional[float] = None
        self._conclude = conclude
        self.inboxes = [inbox for inbox, _ in handlers]
        for inbox, handler in handlers:
            inbox.notify(self.guard(handler))
        self.timer = node.create_timer(period_s, self.guard(tick))

    @property
    def running(self) -> bool:
        return self.exit_code is None

    def guard(self, handler: Handler) -> Callable[[], None]:
        """``handler`` as a callback: not run once the node has ended, its end recorded."""
        def callback() -> None:
            if self.exit_code is None:
                code = guarded_run(self.node, self.name, handler)
                if code is not None:
                    self.end(code)
        return callback

    def kick(self, handler: Handler) -> None:
        """Run ``handler`` now, guarded (what was queued before the callbacks were armed)."""
        self.guard(handler)()

    def end(self, code: int) -> None:
        """The node has ended with ``code``: its callbacks stop, its inboxes keep only queueing
        (the host closes the node after the run)."""
        if self.exit_code is not None:
            return
        self.exit_code, self.ended_at = code, time.monotonic()
        for inbox in self.inboxes:
            inbox.notify(None)
        try:
            self.timer.cancel()
        except Exception:  # noqa: BLE001 - the context may be gone
            pass

    def conclude(self) -> int:
        """After the plant's loop: the node's blocking end (if its context still allows it);
        returns its exit status."""
        assert self.exit_code is not None, "conclude() before the node ended"
        try:
            if self.node.context.ok():
                self._conclude()
        except Exception:  # noqa: BLE001 - context shut down under the wait
            pass
        return self.exit_code
