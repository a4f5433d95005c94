"""The plant node's realtime loop: absolute 2 kHz deadlines, the newest command held (ZOH).

Main entry: :class:`RealtimeLoop`, a part of :class:`~hydraulic_plant.plant_node.PlantNode`
(it uses the node's plant, inbox, publishers and counters): late and missing commands, the
safe command after ``safe_command_timeout``, the slack given to the side threads once a
sample's command is in. docs/NODES.md, "The plant node".
"""
from __future__ import annotations

import time
from array import array

from axis_common.side_work import SLACK
from axis_common.stroke import NO_LIMIT

__all__ = ["RealtimeLoop", "MISSING_AFTER_S"]

#: a late command not arrived this long [s] after its step is missing (counted once)
MISSING_AFTER_S = 0.1


class RealtimeLoop:
    """The realtime run of the plant node (a base class of it: no state of its own)."""

    def _run_realtime(self) -> int:
        """Absolute 2 kHz deadlines, ZOH on the newest command, late/missing bookkeeping."""
        plant, stats, live, loop, sub = self.plant, self.stats, self.live, self.loop, \
            self.cmd_sub
        T, now, has_pending = self.T, time.perf_counter, live.has_pending
        limit = self.samples
        arrived = bytearray(limit + 1 if limit is not None else 1 << 20)
        commands = array("d", bytes(8 * len(arrived)))  # command j, once arrived[j]
        late_pending: set[int] = set()
        self._late_pending = late_pending
        d = self.command_delay  # command j is applied at the step j + d -> j + d + 1
        newest_k, u, fresh_at = -1, 0.0, 0.0
        safe_since = None  # sample from which the safe command is applied
        decode = self.cmd_codec.decode
        status_every = self.status_every
        sent = array("d", bytes(8 * len(arrived)))
        latency = self.latency.add

        def receive(buf) -> None:
            nonlocal newest_k, u, fresh_at
            row = decode(buf)
            for j, _t, cmd in ((row,) if row is not None else (self._decode_command(buf) or ())):
                j = int(j)
                if 0 <= j < len(arrived):
                    if not arrived[j]:
                        latency(now() - sent[j])
                    arrived[j] = 1
                    commands[j] = cmd
                late_pending.discard(j)
                if j > newest_k:
                    newest_k, fresh_at = j, now()

        self._receive = receive
        k = 0
        # prime the loop: the schedule starts once command 0 is there (like lockstep for one
        # sample), so start-up (first reference block, first calls) does not count as late
        self._state(0)
        commands[0] = self._wait_command(0)
        arrived[0], newest_k = 1, 0
        u = 0.0 if d else commands[0]  # before the first d commands: 0 V, as CommandDelay
        self.in_slack = True
        slack, publish_held = self.slack, self._publish_held
        open_slack, opened = SLACK.open_until, -1
        t0 = self._wall0 = fresh_at = now()
        while (limit is None or k < limit) and self.state != "finalized":
            deadline = t0 + (k + 1) * T
            if deadline <= now():  # behind: composed, the controller runs only in our spin
                loop.serve_ready(sub)
            while (remaining := deadline - now()) > 0.0:
                buf = loop.take(sub, remaining)
                if buf is not None:
                    receive(buf)
                    if arrived[k] and opened < k:  # command k is in: the sample's slack
                        opened = k
                        open_slack(deadline)  # the side threads' turn (axis_common.side_work)
                    if slack and arrived[k]:
                        publish_held()
            while (buf := sub.take()) is not None:
                receive(buf)
            if slack and not arrived[k]:  # command k did not come in time
                publish_held()
            self.check_ok()
            j = k - d  # the command due at this step
            on_time = True
            if j >= 0:
                if j < len(arrived) and arrived[j]:
                    u = commands[j]
                else:  # late: the valve holds the last command applied
                    on_time = False
                    self.late += 1
                    late_pending.add(j)
                    if now() - deadline < T:  # on schedule, not catching up after a stall
                        self.late_on_schedule += 1
            if has_pending():
                live.take_pending()
            stale = now() - fresh_at > self.safe_timeout
            if stale != (safe_since is not None):
                safe_since = self._safe_episode(k, stale, safe_since)
            stats.tick(now())
            held = stale or self.state != "active"  # inactive: the valve centred too
            applied = plant.guarded(0.0 if held else u)
            self.command_applied = 1.0 if on_time and not held and plant.limit == NO_LIMIT \
                else 0.0
            if plant.limit != self.limit_shown:
                self._limit_episode(k)
            self._log(k, applied)
            plant.advance(applied)
            if held:
                self.safe_samples += 1
            k += 1
            if k < len(sent):
                sent[k] = now()
            self._state(k)
            if k % status_every == 0:
                self._count_missing(k - d)
                self._status(k)
            if limit is None and k + 1 >= len(arrived):
                arrived.extend(bytes(len(arrived)))
                for grown in (sent, commands):
                    grown.extend(array("d", bytes(8 * (len(arrived) - len(grown)))))
        return k

    def _publish_held(self) -> None:
        """The oldest publication held for the slack."""
        publish, cdr = self.slack.popleft()
        publish(cdr)

    def _run_slack(self) -> None:
        """Every publication still held for the slack, in the order they were held."""
        while self.slack:
            self._publish_held()

    def _safe_episode(self, k: int, stale: bool, since: int | None) -> int | None:
        """Log the start / end of a stretch stepped with the safe command (the first ten,
        then every hundredth); returns the new state."""
        if stale:
            self.safe_episodes += 1
        if not (self.safe_episodes <= 10 or self.safe_episodes % 100 == 0):
            return k if stale else None
        if stale:
            self.log(
                "warning", f"no new valve command for {self.safe_timeout * 1e3:g} ms "
                f"(safe_command_timeout): applying the safe command u = 0 V (valve centred) "
                f"from sample {k}")
            return k
        self.log("warning", f"valve commands again from sample {k}: {k - since} "
                            f"sample(s) were stepped with the safe command")
        return None

    def _count_missing(self, due: int) -> None:
        """The late commands still not in MISSING_AFTER_S after their step are missing from
        now on (counted once: the count only grows, a later arrival changes nothing)."""
        horizon = due - int(round(MISSING_AFTER_S / self.T))
        gone = [j for j in self._late_pending if j <= horizon]
        self._late_pending.difference_update(gone)
        self.missing += len(gone)

    def _drain_late_commands(self) -> None:
        """Realtime: give late commands MISSING_AFTER_S more to arrive after the run, then
        count the missing ones."""
        if self.mode != "realtime":
            return
        deadline = time.monotonic() + MISSING_AFTER_S
        while self._late_pending and (remaining := deadline - time.monotonic()) > 0.0:
            buf = self.loop.take(self.cmd_sub, remaining)
            if buf is not None:
                self._receive(buf)
        self.missing += len(self._late_pending)
        self._late_pending.clear()
