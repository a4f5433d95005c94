"""Run identity: which graph run a message belongs to, and what a node does with another's.

Main entries: :class:`RunIdentity` (a node's id: fixed by ``run_id`` or adopted from the
plant), :class:`RunRows` (a topic's decoder that refuses other runs' messages),
:class:`ForeignRun`, :func:`check_single_publisher` (for ``Clock`` topics, which carry no id).
Why and how: docs/NODES.md, "Run identity". No rclpy import.
"""
from __future__ import annotations

import time
import uuid
from typing import Callable, Optional

from .codec import RawArray, decode_rows, message_run
from .common_params import RUN_ID

__all__ = ["RUN_ID", "ForeignRun", "RunIdentity", "RunRows", "new_run_id", "publisher_names",
           "check_single_publisher"]



_UNKNOWN = "_UNKNOWN_"  # rmw's placeholder for a node name not (yet) known


def new_run_id() -> str:
    """A fresh run id: 12 hex digits of a random UUID."""
    return uuid.uuid4().hex[:12]


class ForeignRun(RuntimeError):
    """A message of another run (or of none) on one of this run's topics."""


def publisher_names(node, topic: str, settle_s: float = 1.5) -> list[str]:
    """``/ns/name`` of every publisher DDS lists for ``topic`` (empty if the query fails).

    The node names of a participant just discovered arrive a little after its endpoints (ROS
    sends them on a discovery topic of its own): for up to ``settle_s`` the graph is asked
    again while a name is unknown (the cache is filled by the middleware's own thread)."""
    deadline = time.monotonic() + settle_s
    while True:
        try:
            infos = node.get_publishers_info_by_topic(topic)
        except Exception:  # noqa: BLE001 - graph query under a shut-down context
            return []
        names = [f"{i.node_namespace.rstrip('/')}/{i.node_name}" for i in infos]
        if not any(_UNKNOWN in n for n in names) or time.monotonic() >= deadline:
            return [n if _UNKNOWN not in n else "(a node whose name DDS has not given yet)"
                    for n in names]
        time.sleep(0.05)


def _domain(node) -> str:
    try:
        return str(node.context.get_domain_id())
    except Exception:  # noqa: BLE001
        return "?"


def check_single_publisher(node, topic: str, count: int) -> None:
    """Raise :class:`ForeignRun` if ``topic`` (whose messages carry no run id) has more than
    one publisher: a second graph's or a stray node's."""
    if count > 1:
        names = ", ".join(publisher_names(node, topic)) or f"{count} publishers"
        raise ForeignRun(f"{topic} has {count} publishers ({names}), expected this run's "
                         f"plant only: a second graph in this namespace on ROS_DOMAIN_ID "
                         f"{_domain(node)}, or a stray publisher")


class RunIdentity:
    """The run id of one node: fixed by ``run_id``, or adopted from the first message.

    Parameters
    ----------
    run_id : str
        The node's ``run_id`` parameter; ``""`` = adopt (see :meth:`check`).
    node : rclpy.node.Node, optional
        Queried for the publishers of a topic when a foreign message arrives.
    """

    def __init__(self, run_id: str = "", node=None) -> None:
        self.id = run_id
        self.adopted = False
        self.node = node

    @property
    def known(self) -> bool:
        return bool(self.id)

    def adopt(self, run_id: str) -> None:
        """Take ``run_id`` as this node's (only while none is known)."""
        if not self.id and run_id:
            self.id, self.adopted = run_id, True

    def check(self, buf, topic: str) -> None:
        """Return if ``buf`` belongs to this run (adopting its id if none is known yet), else
        raise :class:`ForeignRun` naming the topic, both ids and the topic's publishers."""
        found: Optional[str] = message_run(buf)
        if found is None:
            return  # malformed: the decoder reports it
        if not self.id:
            self.adopt(found)
            if found:
                return
        if found == self.id:
            return
        raise ForeignRun(self.describe(topic, found))

    def describe(self, topic: str, found: str) -> str:
        names = publisher_names(self.node, topic) if self.node is not None else []
        what = f"run '{found}'" if found else "no run id (a message typed by hand?)"
        return (f"{topic}: a message of {what}, not of this run '{self.id}'; publishers of "
                f"{topic}: {', '.join(names) or 'none listed'}: a second graph in this "
                f"namespace on ROS_DOMAIN_ID {_domain(self.node)}, or a stray publisher. "
                f"Stopping before acting on it")


class RunRows:
    """Decoder of one topic's messages with any row count, of this run only.

    Fast path: a :class:`~axis_common.codec.RawArray` per row count, labelled with the run id.
    Anything else goes through :func:`~axis_common.codec.decode_rows` (a malformed message is
    passed to ``warn`` and skipped, counted in ``bad``) and then :meth:`RunIdentity.check`
    (a message of another run raises :class:`ForeignRun`).
    """

    def __init__(self, contract, run: RunIdentity, topic: str,
                 warn: Callable[[str], None]) -> None:
        self.contract, self.run, self.topic, self.warn = contract, run, topic, warn
        self.codecs: dict[int, RawArray] = {}
        probe = RawArray(contract, 1, run.id)
        self.data_start, self.row_bytes = probe.data_start, 8 * contract.width
        self.bad = 0

    def rows(self, buf) -> tuple[tuple, int]:
        """``(flat values, rows)`` of a message; ``((), 0)`` for a malformed one."""
        run_id = self.run.id
        n, rest = divmod(len(buf) - self.data_start, self.row_bytes)
        if n >= 1 and not rest:
            codec = self.codecs.get(n)
            if codec is None or codec.run_id != run_id:
                codec = self.codecs[n] = RawArray(self.contract, n, run_id)
            values = codec.decode(buf)
            if values is not None:
                return values, n
        rows, problem = decode_rows(buf, self.contract)
        if problem:
            self.bad += 1
            if self.bad <= 10 or self.bad % 1000 == 0:
                self.warn(f"ignoring malformed message ({self.bad} so far): {problem}")
            return (), 0
        self.run.check(buf, self.topic)
        if self.run.id != run_id:  # adopted: the fast path carries the new label from now on
            self.data_start = RawArray(self.contract, 1, self.run.id).data_start
        return tuple(v for row in rows for v in row), len(rows)
