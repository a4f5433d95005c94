"""The controller's lifecycle: standby while not active, one commanding controller per axis,
and a bumpless start when activated during a run.

Main entry: :class:`Switch` (one per controller node). docs/NODES.md, "Managed nodes".

- Not active (unconfigured, inactive): the law keeps running on every state and reference
  (standby: its adaptive estimates and filters stay warm), but the node publishes no command
  and no diagnostics rows; it listens to the commands on the axis instead (what another
  controller sends).
- Activation is refused while another node that publishes on the command topic is active (or
  is a plain node, which may command at any time), asked through its ``~/get_state`` service.
- Activated during a run, the first command is the one of the newest state answered in
  standby, sent at once. The commands are the law's own plus an offset that starts as the
  difference between the last command on the axis and the law's first, and shrinks
  linearly to 0 by at most ``switch.max_step`` per sample: the first command is at most that
  far from the last one on the axis, and the law's own dynamics pass unchanged (a rate limit
  would sit inside the loop, and an integrating law would wind up against it). When the valve was centred meanwhile (that command is older than
  ``switch.valve_hold``, or the plant was deactivated: followed on its
  ``~/transition_event``), the standby run did not close the loop: the law is reset (its
  integrators and estimates wound up against a valve it did not move), the newest state gets
  0 V and the blend starts from 0 V.
- A law that faults in standby (its prescribed bounds broken while another law, or none,
  commanded) computes no more; its activation is refused with the fault.
  Activated before any command was sent on the axis (a managed bring-up), the law commands
  from its first sample, as an unmanaged controller does.
"""
from __future__ import annotations

import math

from axis_common.contract import COMMAND, sample_time_of
from axis_common.health import standby_health
from axis_common.lifecycle import COMMANDING, peer_states
from axis_common.transport import lockstep_qos

__all__ = ["Switch"]


class Switch:
    """Standby, activation and the bumpless start of one controller node."""

    def __init__(self, node, values: dict) -> None:
        self.node = node
        self.commanding = False
        self.blending = False
        self.start_from = 0.0   # the command the start begins from [V]
        self.offset, self.blend_n = 0.0, 1  # its offset from the law's first command [V]
        self.blend_k0 = 0  # the sample of that command
        #: (k, u): the newest state answered (standby) or commanded (active) and its command
        self.last: tuple[int, float] | None = None
        self.seen: tuple[int, float] | None = None  # the newest command of another controller
        self.seen_centred = False  # seen is the plant's centring of the valve, no command
        self.watch = None  # Inbox on the command topic while not active
        self.blend_samples = 0
        #: the plant applies commands (its lifecycle state, followed from its
        #: ~/transition_event; an inactive plant centres the valve and ignores them)
        self.plant_active = True
        self.followed: set[str] = set()  # the nodes whose ~/transition_event it follows
        #: command_applied of the newest state it commanded: 0 when the plant did not apply
        #: the command before (inactive: the valve centred; realtime: also a late one)
        self.applied = 1.0
        #: the fault of the law in standby (its bounds broken while another controller, or
        #: none, commanded): it computes no more and cannot be activated
        self.broken: str | None = None
        self.status_at = 0  # the sample of the next standby status
        self.configure(values)

    def configure(self, values: dict) -> None:
        """(Re)read ``switch.max_step`` [V] and ``switch.valve_hold`` [s] (live parameters)."""
        self.max_step = float(values["switch.max_step"])
        self.valve_hold = int(math.floor(float(values["switch.valve_hold"])
                                         / float(values["sample_time"]) + 1e-9))

    # -- per sample -------------------------------------------------------------------------
    def standby(self, k: int, u: float | None) -> None:
        """Not active: sample ``k``'s command ``u`` computed and not sent (None: the law is
        broken, nothing computed); the commands other controllers sent meanwhile noted; a
        status on /diagnostics once per second of samples."""
        if k >= self.status_at:
            self._status(k)
        if u is None:
            return
        self.last = (k, u)
        if self.watch is None:
            self.watch = self.node.inbox(COMMAND.name, lockstep_qos(100))
        self._drain()

    def _status(self, k: int) -> None:
        self.follow_plant()  # a publisher of the state whose name was not known yet
        node = self.node
        t = sample_time_of(k, node.T)
        node.health.publisher.publish(standby_health(node.state, self.broken or "", k, t), t)
        self.status_at = k + node.health.every

    def _drain(self) -> None:
        """The newest command another controller sent, from what the watch queued (ignored
        while the plant is inactive: it does not apply them)."""
        decode, take = self.node.cmd_codec.decode, self.watch.take
        while (buf := take()) is not None:
            row = decode(buf)
            if row is not None and self.plant_active and \
                    (self.seen is None or row[0] >= self.seen[0]):
                self.seen, self.seen_centred = (int(row[0]), row[2]), False

    def follow_plant(self) -> None:
        """Subscribe to the lifecycle transitions (``~/transition_event``) of each node that
        publishes the state and is not followed yet. Asked at the first state, at each
        standby status and at each transition: the graph can know a publisher before its
        node's name (rmw's ``_NODE_NAME_UNKNOWN_`` until that node's discovery message came),
        and a subscription made on that name would never hear the plant."""
        from lifecycle_msgs.msg import TransitionEvent

        node = self.node
        for info in node.get_publishers_info_by_topic(node.state_sub.topic):
            if info.node_name.startswith("_NODE_NAME_UNKNOWN"):
                continue
            name = info.node_namespace.rstrip("/") + "/" + info.node_name
            if name not in self.followed:
                self.followed.add(name)
                node.create_subscription(TransitionEvent, f"{name}/transition_event",
                                         self._plant_event, 10)

    def _plant_event(self, event) -> None:
        """The plant reached a primary state: inactive (or any but active) centres the
        valve, so a later start is from 0 V."""
        label = event.goal_state.label
        if label.endswith("ing"):  # configuring, activating, ...: not there yet
            return
        self._plant_is(label == "active")

    def _plant_is(self, active: bool) -> None:
        if self.plant_active and not active:
            self.seen, self.seen_centred = (self.node.next_k - 1, 0.0), True
        self.plant_active = active

    def broke(self, k: int, fault) -> None:
        """The law faulted in standby at sample ``k``: said once, activation refused."""
        where = f", chi_{fault.index}" if fault.index else ""
        self.broken = (f"its law faulted in standby at t = {fault.time:.6f} s (sample {k}"
                       f"{where}): {fault.cause}")
        self.node.get_logger().warning(f"{self.broken}; it computes no more (restart the node "
                                       f"to use it again)")
        self._status(k)

    def blend(self, k: int, u: float) -> float:
        """The command sent for the law's ``u`` while the bumpless start lasts: the law's
        own plus an offset that shrinks linearly to 0 over ``n`` samples, ``n`` the fewest
        that keep each sample's share within ``switch.max_step``. The law's dynamics pass
        unchanged (no rate limit inside the loop for an integrating law to wind up
        against); the step between two commands is the law's own plus at most
        ``switch.max_step``, the first from the command before it at most that."""
        if self.blend_samples == 0:  # the first command of the start: fix the offset
            self.offset, self.blend_k0 = self.start_from - u, k
            self.blend_n = max(1, math.ceil(abs(self.offset) / self.max_step - 1e-12))
            self.node.log("info", f"bumpless start at sample {k}: offset {self.offset!r} V "
                                  f"(from {self.start_from!r} V, the law's {u!r} V) to 0 over "
                                  f"{self.blend_n} sample(s)", "switch")
        self.blend_samples += 1  # commands sent (realtime: fewer than samples if behind)
        done = k - self.blend_k0 + 1  # samples, this one included
        left = self.blend_n - done
        if left <= 0:
            self.blending = False
            self.node.log("info", f"bumpless start: the law's command reached at sample {k} "
                                  f"after {done} sample(s)", "switch")
            return u
        return u + self.offset * left / self.blend_n

    # -- transitions ------------------------------------------------------------------------
    def refusal(self, transition: str) -> str | None:
        if transition != "activate":
            return None
        if self.broken is not None:
            return self.broken
        topic = self.node.cmd_pub.topic_name
        others = {name: state for name, state in peer_states(self.node, topic).items()
                  if state in COMMANDING}
        if not others:
            return None
        return ("another controller commands this axis: " + ", ".join(
            f"{name} ({state})" for name, state in sorted(others.items()))
            + f" on {topic}; deactivate it first")

    def entered(self, transition: str) -> None:
        node = self.node
        if transition == "activate":
            self._activated()
        elif self.commanding:  # deactivate, shutdown: no command from now on
            node.keep_diagnostics_after(None)  # the rows of the samples it commanded
            self.commanding = False
            self.blending = False
            if self.last is not None and self.plant_active and self.applied != 0.0:
                # its own last command: the valve's until the plant stops holding it
                self.seen, self.seen_centred = self.last, False
            elif self.last is not None and self.plant_active:
                # the plant did not apply its command before (inactive, its transition event
                # not heard; in realtime also a late one): a later start is from 0 V
                self.seen, self.seen_centred = (node.next_k - 1, 0.0), True
            node.get_logger().info(f"{node.state}: no commands after sample "
                                   f"{node.next_k - 1} (the law runs on in standby)")

    def _activated(self) -> None:
        node = self.node
        self.commanding = True
        if self.watch is not None:
            self._drain()
            node.destroy_subscription(self.watch.subscription)
            self.watch = None
        if self.last is None:  # before the first state: the run starts with this law
            return
        # the standby rows of samples another controller commanded are not this one's record
        node.keep_diagnostics_after(self.seen[0] if self.seen is not None else -1)
        k, u = self.last
        if self.seen is None:  # no command on the axis yet: the law's own, at once
            node.send_now(k, u)
            return
        j, u_seen = self.seen
        # the newest state may be commanded already (by the controller just deactivated):
        # then the next state's command is the first
        first = k if k > j else j + 1
        centred = self.seen_centred or first - 1 - j > self.valve_hold
        self.start_from, self.blending, self.blend_samples = \
            (0.0 if centred else u_seen), True, 0
        how = f"the last command on the axis, sample {j}"
        if centred:
            # its standby run did not close the loop (the valve was centred): the law's
            # integrators and estimates start again; the newest state gets the centred valve
            node.law.reset()
            how += ", centred since: the law restarts"
        node.get_logger().info(
            f"active from sample {first}: bumpless start from {self.start_from:.17g} V ({how})"
            f" towards the law's {u:.17g} V, at most {self.max_step:g} V per sample")
        if first == k:
            node.send_now(k, self.start_from if centred else self.blend(k, u))
