"""Plant node ``hydraulic_plant``: the valve-controlled cylinder core behind the wire contract.

``ros2 run hydraulic_plant plant_node --ros-args --params-file config/default.yaml``. Main entry:
:class:`PlantNode` (holds a :class:`~hydraulic_plant.model.HydraulicPlant`, adds no mathematics,
owns the run: state, sample clock, ``/clock``, plant_log, plant_status). Its lockstep and
realtime loops, and its exit statuses: docs/NODES.md, "The plant node".
"""
from __future__ import annotations

import copy
import math
import sys
import time
from collections import deque

from rclpy.duration import Duration
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from axis_common.codec import RawArray, encode_clock
from axis_common.contract import (CLOCK_TOPIC, COMMAND, JOINT_STATES, PLANT_LOG, PLANT_STATUS,
                                  REFERENCE, SAMPLE_CLOCK, STATE, first_block_rows,
                                  sample_time_of)
from axis_common.health import TASKS, DiagnosticsPublisher, plant_health
from axis_common.stroke import NO_LIMIT, limit_text
from axis_common.node_support import (EXIT_FAULT, EXIT_FOREIGN, EXIT_OK, EXIT_PEER,
                                      FAULT_FOREIGN, FAULT_INTERRUPTED, FAULT_PEER,
                                      FAULT_LIMIT, FAULT_PLANT, WRITER_DEPTH, Interrupted,
                                      PeerError, log_line, peers_matched, run_node,
                                      status_qos)
from axis_common.lifecycle import COMMANDING, ManagedNode, peer_states
from axis_common.paramspec import ParamError
from axis_common.ros_params import LiveParameters
from axis_common.side_work import SLACK
from axis_common.run_identity import ForeignRun, RunIdentity, RunRows, new_run_id
from axis_common.transport import lockstep_qos
from .delay import CommandDelay
from .histogram import Histogram as _Histogram
from .joint_state import JointStateEncoder
from .model import HydraulicPlant, PlantFault
from .parameters import PLANT_CORE, PLANT_NODE
from .realtime_loop import RealtimeLoop

__all__ = ["PlantNode", "main"]

_RESEND_S = 2.0       # resend state 0 if command 0 has not come by then
_SLICE_S = 0.25       # longest single wait (checks for a vanished peer in between)
_SETTLE_S = 0.1       # after the peers matched, before sample 0


class PlantNode(RealtimeLoop, ManagedNode):
    """The plant node (docs/NODES.md, "The plant node")."""

    def __init__(self) -> None:
        super().__init__(PLANT_NODE.node_name)
        self.live = LiveParameters(self, PLANT_NODE, on_change=self._apply)
        self.check_overrides()
        values = self.live.values
        self.plant = HydraulicPlant(PLANT_CORE.select(values))
        self.plant.warm_up()  # the compiled step loaded before the first sample
        self.T = self.plant.sample_time
        self.mode = values["run_mode"]
        duration = float(values["duration"])
        self.samples = int(round(duration / self.T)) if duration > 0.0 else None
        self.clock_divider = int(values["clock_divider"])
        self.status_every = max(1, int(round(float(values["status_period"]) / self.T)))
        self.command_timeout = float(values["command_timeout"])
        self.safe_timeout = float(values["safe_command_timeout"])
        self.command_delay = int(values["command_delay"])
        self.safe_samples = 0
        self.safe_episodes = 0
        self.limit_shown = 0  # the guard's limit last logged (axis_common.stroke)
        self.limit_episodes = 0
        self.peer_timeout = float(values["peer_timeout"])
        self.wait_for = str(values["wait_for_subscriber"])
        self.add_on_set_parameters_callback(self._check_with_plant)
        self.running = False  # the run has started (lifecycle: cleanup refused then)

        # realtime: only the newest state matters (a reader that fell behind gets it, not a
        # repair of the backlog); lockstep: every state, repaired if a reader missed one
        self.state_pub = self.create_publisher(
            Float64MultiArray, STATE.name,
            lockstep_qos(1 if self.mode == "realtime" else WRITER_DEPTH))
        clock_qos = lockstep_qos(max(10, WRITER_DEPTH // self.clock_divider))
        self.clock_pubs = [self.create_publisher(Clock, SAMPLE_CLOCK, clock_qos)]
        if values["publish_clock"]:
            self.clock_pubs.append(self.create_publisher(Clock, CLOCK_TOPIC, clock_qos))
        self.status_pub = self.create_publisher(Float64MultiArray, PLANT_STATUS.name,
                                                status_qos())
        self.log_batch = int(values["log_batch"])
        self.log_pub = self.create_publisher(Float64MultiArray, PLANT_LOG.name,
                                             lockstep_qos(max(10, WRITER_DEPTH // self.log_batch)))
        self.diagnostics = DiagnosticsPublisher(  # with every plant_status
            self, TASKS["hydraulic_plant"], lambda: self.run_identity.id)
        self.late_warn = float(values["diagnostics.late_warn"])
        self.last_status: dict | None = None
        self.joint_state = JointStateEncoder(values)  # every joint_state.every samples
        self.joint_pub = self.create_publisher(
            JointState, JOINT_STATES, lockstep_qos(max(10, WRITER_DEPTH // self.joint_state.every)))
        self.cmd_sub = self.inbox(COMMAND.name, lockstep_qos(100))
        self._publish_state = self.state_pub.publish
        self._publish_status = self.status_pub.publish
        self._publish_clocks = tuple(p.publish for p in self.clock_pubs)
        run_id = str(values["run_id"]) or new_run_id()
        self.run_identity = RunIdentity(run_id, self)
        self.state_codec = RawArray(STATE, 1, run_id)
        self.cmd_codec = RawArray(COMMAND, 1, run_id)
        self.status_codec = RawArray(PLANT_STATUS, 1, run_id)
        self.log_codec = RawArray(PLANT_LOG, self.log_batch, run_id)
        # the block being filled: the first is shorter (contract.BLOCK_PHASE)
        self.log_block = RawArray(PLANT_LOG, first_block_rows(PLANT_LOG.name, self.log_batch),
                                  run_id)
        self.log_rows: list[float] = []
        #: the state row's command_applied: the step into this sample applied its due command
        self.command_applied = 1.0
        self.sent = (*self.plant.measured(), 1.0)  # the state last published (_state)
        # realtime, once the schedule runs: publications held for the slack of the sample
        # (docs/NODES.md, "The plant node")
        self.in_slack = False
        self.slack: deque = deque()  # (publish, cdr), oldest first
        self.cmd_rows = RunRows(COMMAND, self.run_identity, self.cmd_sub.topic,
                                self._warn_bad_command)
        self.stats = _Histogram()
        self.latency = _Histogram()  # realtime: state k published -> command k taken
        self.late = 0
        self.late_on_schedule = 0  # realtime: late although the plant stepped on time
        self.missing = 0
        self.published = 0
        self.bad_commands = 0
        n = "until stopped" if self.samples is None else f"{self.samples} samples"
        self.get_logger().info(
            f"{self.mode} run {run_id}, {n} at T = {self.T * 1e3:g} ms; waiting for the "
            f"controller and the reference generator (peer_timeout {values['peer_timeout']:g} s)")
        self._status(0)  # latched: nodes without a run_id adopt the run's id from it

    # -- parameters ---------------------------------------------------------------------
    def _apply(self, values: dict, changed: frozenset) -> None:
        """LiveParameters hands an accepted snapshot over between two steps."""
        core = PLANT_CORE.select(values)
        if any(name in core for name in changed):
            self.plant.update_params(core)
            self.joint_state.update(values)
            self.log("info", f"parameter change (revision {self.live.applied_revision}) "
                             f"applied from sample {self.plant.k} (the step "
                             f"{self.plant.k} -> {self.plant.k + 1} on)", "parameter change")
            later = sorted(n for n in changed if n.startswith("initial_"))
            if later:
                self.log("info", f"{', '.join(later)}: take effect at the next run only")
        self.command_timeout = float(values["command_timeout"])
        self.safe_timeout = float(values["safe_command_timeout"])

    def _check_with_plant(self, parameters) -> "SetParametersResult":  # noqa: F821
        """Dry-run a change on a copy of the plant (position-dependent end-stop rule)."""
        from rcl_interfaces.msg import SetParametersResult

        SLACK.wait()  # on the side thread: in the loop's slack (axis_common.side_work)
        changes = {p.name: p.value for p in parameters if p.name in PLANT_CORE}
        if changes:
            try:
                copy.copy(self.plant).update_params(changes)
            except ParamError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- publishing ---------------------------------------------------------------------
    def _state(self, k: int) -> None:
        # the state itself unless sensor.* are set; kept for plant_log row k (_log): a live
        # sensor.* change before it would make measured() give another value for sample k
        y, v, p1, p2 = self.plant.measured()
        self.sent = y, v, p1, p2, ok = y, v, p1, p2, self.command_applied
        self._publish_state(self.state_codec.encode((k, sample_time_of(k, self.T), y, v, p1, p2,
                                                     ok)))
        self.published += 1
        if k % self.joint_state.every == 0:
            cdr = self.joint_state.encode(sample_time_of(k, self.T), y, v, p1, p2)
            if self.in_slack:
                self.slack.append((self.joint_pub.publish, cdr))
            else:
                self.joint_pub.publish(cdr)
        if k % self.clock_divider == 0:
            if self.in_slack:
                cdr = self._clock_cdr(k)
                self.slack.extend((publish, cdr) for publish in self._publish_clocks)
            else:
                self._publish_clock_at(k)

    def _log(self, k: int, u: float) -> None:
        """plant_log: the state of sample k as published (measured), the command applied
        from k to k+1, the true state of sample k (contract.PLANT_LOG)."""
        rows = self.log_rows
        rows.append(k)
        rows.append(sample_time_of(k, self.T))
        rows.extend(self.sent)  # _state(k) came first
        rows.append(u)
        rows.extend(self.plant.state)
        if len(rows) == self.log_block.size_values:
            cdr = self.log_block.encode(rows)
            rows.clear()
            self.log_block = self.log_codec
            if self.in_slack:
                self.slack.append((self.log_pub.publish, cdr))
            else:
                self.log_pub.publish(cdr)

    def _flush_log(self, k: int | None = None) -> None:
        """The publications still held for the slack, the rows still held and (``k``) the last
        state with u = nan: before a final status."""
        self._run_slack()
        if k is not None:  # state k was published (the last _state call)
            self.log_rows.extend((k, sample_time_of(k, self.T), *self.sent, math.nan,
                                  *self.plant.state))
        n = len(self.log_rows) // PLANT_LOG.width
        if n:
            self.log_pub.publish(RawArray(PLANT_LOG, n, self.run_identity.id).encode(
                self.log_rows))
            self.log_rows.clear()

    def _clock_cdr(self, k: int) -> bytes:
        return encode_clock(int(round(sample_time_of(k, self.T) * 1e9)))

    def _publish_clock_at(self, k: int) -> None:
        cdr = self._clock_cdr(k)
        for publish in self._publish_clocks:
            publish(cdr)

    def _status(self, k: int, fault: float = 0.0, finished: bool = False) -> None:
        s = self.stats
        row = (k, sample_time_of(k, self.T), self.late, self.missing, s.percentile(0.5),
               s.percentile(0.99), s.max if s.count else math.nan, fault,
               1.0 if finished else 0.0, self.published, self.live.applied_revision,
               self.safe_samples, self.plant.limit_samples)
        self._publish_status(self.status_codec.encode(row))
        status = dict(zip(PLANT_STATUS.fields, row))
        self.diagnostics.publish(plant_health(status, self.last_status, self.late_warn),
                                 status["t"])
        self.last_status = status

    # -- peers --------------------------------------------------------------------------
    def _missing_peers(self) -> list[str]:
        missing = []
        state, command = self.state_pub.topic_name, self.cmd_sub.topic
        reference = self.resolve_topic_name(REFERENCE.name)
        commanders = {(i.node_namespace, i.node_name)
                      for i in self.get_publishers_info_by_topic(command)}
        readers = {(i.node_namespace, i.node_name)
                   for i in self.get_subscriptions_info_by_topic(state)}
        if not commanders & readers:
            missing.append(f"a controller (a node subscribing {state} and publishing {command})")
        if self.count_publishers(reference) == 0:
            missing.append(f"a reference generator (a publisher of {reference})")
        # what the recorder reads (not the 2 kHz state, not the global /clock)
        pubs = (self.log_pub, self.clock_pubs[0], self.status_pub)
        if self.wait_for and not self.subscriber_ready(self.wait_for, pubs):
            missing.append(f"node '{self.wait_for}' subscribed to "
                           f"{', '.join(p.topic_name for p in pubs)} (wait_for_subscriber)")
        return missing

    def _check_time_master(self) -> None:
        """Warn if another node publishes the global /clock too (two time masters)."""
        if len(self.clock_pubs) < 2:
            return
        others = [f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                  for i in self.get_publishers_info_by_topic(CLOCK_TOPIC)
                  if (i.node_namespace, i.node_name) != (self.get_namespace(), self.get_name())]
        if others:
            self.get_logger().warning(
                f"{CLOCK_TOPIC} is also published by {', '.join(others)}: two time masters on "
                f"ROS_DOMAIN_ID {self.context.get_domain_id()}; give all plants but one "
                f"publish_clock:=false (launch.sh --no-clock)")

    def wait_for_peers(self, timeout_s: float) -> None:
        """Until the peers are there and every discovered reader/writer of ours is matched.

        Checked twice, ``_SETTLE_S`` apart, so endpoints discovered meanwhile are matched too.
        """
        deadline = time.monotonic() + timeout_s
        # the joint states too: a recorder's reader of them matched late missed sample 0's
        # (test_bag in a clean-clone run: joint states from sample 20 on)
        pubs = (self.state_pub, *self.clock_pubs, self.log_pub, self.status_pub, self.joint_pub)
        settled = False
        while True:
            self.check_ok()
            missing = self._missing_peers()
            if not missing and self.cmd_sub.publisher_count() >= 1 \
                    and peers_matched(self, pubs, (self.cmd_sub,)):
                if settled:
                    break
                settled = True
                self.loop.spin_for(_SETTLE_S)
                continue
            settled = False
            if time.monotonic() >= deadline:
                missing = missing or ["the matching of the discovered subscribers"]
                raise PeerError(f"missing peer(s) after {timeout_s:g} s (peer_timeout): "
                                f"{'; '.join(missing)}. Are they running, in ROS_DOMAIN_ID "
                                f"{self.context.get_domain_id()}?")
            self.loop.spin_for(0.02)
        extra = f" and '{self.wait_for}'" if self.wait_for else ""
        self.get_logger().info(f"controller, reference generator{extra} present: starting")
        self._check_time_master()

    def _fail(self, k: int, fault: float, text: str) -> None:
        self.get_logger().error(text)
        self._flush_log()
        self._status(k, fault=fault)
        self._flush(2.0)

    def _flush(self, timeout_s: float) -> bool:
        pubs = (self.state_pub, *self.clock_pubs, self.log_pub, self.status_pub,
                self.diagnostics.pub)
        return self.loop.flush(pubs, timeout_s)  # composed: serving the others meanwhile

    # -- commands -----------------------------------------------------------------------
    def _warn_bad_command(self, text: str) -> None:
        self.bad_commands += 1
        self.log("warning", text)

    def _decode_command(self, buf: bytes) -> list | None:
        """Rows of a command message (of this run: raises ForeignRun otherwise), None if
        malformed."""
        values, n = self.cmd_rows.rows(buf)
        w = COMMAND.width
        return [values[i:i + w] for i in range(0, w * n, w)] or None

    def _wait_command(self, k: int) -> float:
        """Lockstep: the command of sample ``k`` (within ``command_timeout``).

        Sample 0 is start-up: the controller and the reference generator may still be waiting
        for the recorder, so it gets ``peer_timeout``, and state 0 is sent once more after
        ``_RESEND_S`` (should a reader have matched too late on its side; the controller
        ignores the repetition, a recording then holds state 0 twice).
        """
        take, decode = self.cmd_sub.take, self.cmd_codec.decode
        start = time.monotonic()
        timeout, what = (self.peer_timeout, "peer_timeout") if k == 0 else \
            (self.command_timeout, "command_timeout")
        resend_at = start + _RESEND_S if k == 0 else math.inf
        while True:
            buf = take()
            if buf is None:
                buf = self.loop.take(self.cmd_sub, _SLICE_S)
            if buf is not None:
                row = decode(buf)
                rows = (row,) if row is not None else (self._decode_command(buf) or ())
                for j, _t, u in rows:
                    if j == k:
                        return u
                continue  # stale (j < k) or not for this sample
            self.check_ok()
            now = time.monotonic()
            if now >= resend_at:
                resend_at = math.inf
                self.get_logger().warning(f"no command 0 after {_RESEND_S:g} s: sending state 0 "
                                          f"again")
                self._state(0)
                continue
            if now - start >= timeout:
                raise PeerError(f"no valve command for sample {k} within {timeout:g} s ({what})")
            if self.cmd_sub.publisher_count() == 0:
                raise PeerError(f"the controller left while the plant waited for the "
                                f"command of sample {k} ({self.cmd_sub.topic} has no publisher)")

    # -- lifecycle ----------------------------------------------------------------------
    def refusal(self, transition: str) -> str | None:
        if transition == "cleanup" and self.running:
            return ("the run is in progress (deactivate centres the valve, shutdown ends the "
                    "run)")
        if transition == "activate" and self.running:
            # its command would reach the valve in one step: the controller starts bumpless
            # (ppc_controller.switch) only when it is activated after the plant
            active = sorted(f"{name} ({state})" for name, state
                            in peer_states(self, self.cmd_sub.topic).items() if state in COMMANDING)
            if active:
                return (f"a controller may command {self.cmd_sub.topic}: {', '.join(active)}; "
                        f"deactivate it first, then activate the plant, then the controller "
                        f"(its command then starts from the centred valve)")
        return None

    def entered(self, transition: str, previous: str) -> None:
        if not self.running:
            return
        if transition == "deactivate":
            self.get_logger().warning(f"inactive from sample {self.plant.k}: the safe command "
                                      f"u = 0 V (valve centred), valve commands ignored")
        elif transition == "activate":
            self.get_logger().info(f"active again from sample {self.plant.k}: valve commands "
                                   f"applied")

    def _start_managed(self) -> bool:
        """``lifecycle.autostart``, then wait until active; False: shut down before that."""
        self.autostart(bool(self.live.values["lifecycle.autostart"]))
        try:
            self.wait_for_state("active")
        except Interrupted:
            if self.state != "finalized":
                raise
            self.get_logger().info("shut down before the run started")
            return False
        return True

    # -- runs ---------------------------------------------------------------------------
    def run(self) -> int:
        if not self._start_managed():
            return EXIT_OK
        self.running = True
        try:
            self.wait_for_peers(float(self.live.values["peer_timeout"]))
        except PeerError as exc:
            self._fail(0, FAULT_PEER, str(exc))
            return EXIT_PEER
        except ForeignRun as exc:
            self._fail(0, FAULT_FOREIGN, f"foreign publisher: {exc}")
            return EXIT_FOREIGN
        self._wall0 = time.perf_counter()
        self._wall1 = None
        try:
            try:
                k = self._run_lockstep() if self.mode == "lockstep" else self._run_realtime()
            finally:
                SLACK.release()  # no schedule any more: the side threads run freely
            self._wall1 = time.perf_counter()
        except PlantFault as fault:
            k = self.plant.k
            code = FAULT_LIMIT if fault.limit else FAULT_PLANT
            self._fail(k, code, f"plant fault at t = {fault.time:.9g} s (sample {k}): "
                                f"{fault.cause}")
            self._report("run stopped by a plant fault", k)
            return EXIT_FAULT
        except PeerError as exc:
            self._fail(self.plant.k, FAULT_PEER, str(exc))
            self._report("run stopped", self.plant.k)
            return EXIT_PEER
        except ForeignRun as exc:
            self._fail(self.plant.k, FAULT_FOREIGN, f"foreign publisher: {exc}")
            self._report("run stopped", self.plant.k)
            return EXIT_FOREIGN
        except (KeyboardInterrupt, Interrupted):
            self._interrupted_status()
            self._report("run interrupted", self.plant.k)
            raise
        except Exception:
            if not self.context.ok():  # a publish under a context SIGINT just shut down
                self._report("run interrupted", self.plant.k)
            raise
        ended = "run finished" if k == self.samples else "run ended by the shutdown transition"
        if k % self.clock_divider:
            self._publish_clock_at(k)
        self._drain_late_commands()
        self._flush_log(k)
        self._status(k, finished=True)
        acked = self._flush(5.0)
        self._report(ended, k, "" if acked else
                     " (not every subscriber acknowledged the last messages)")
        return EXIT_OK

    def _interrupted_status(self) -> None:
        """SIGINT / SIGTERM: a last status with ``fault = 3`` (FAULT_INTERRUPTED) so that the
        peers and the recorder end, if the context still allows it (rclpy's handlers usually
        shut it down first; the peers then see the plant's publishers go)."""
        try:
            if self.context.ok():
                self._status(self.plant.k, fault=FAULT_INTERRUPTED)
                self.status_pub.wait_for_all_acked(Duration(seconds=0.5))
        except Exception:  # noqa: BLE001 - context shut down under the publish
            pass

    def _report(self, what: str, k: int, note: str = "") -> None:
        """One ``key=value`` line (launch.sh and the benchmark read it); ``wall`` is the
        loop's time (realtime: from the start of the schedule), not start-up or flushing."""
        wall = (self._wall1 or time.perf_counter()) - self._wall0
        s, sim = self.stats, k * self.T
        log_line(self, "info",
             f"{what}: samples={k} sim_time={sim:.6g} s wall={wall:.3f} s "
             f"realtime_ratio={sim / wall if wall > 0 else math.inf:.3f} "
             f"samples_per_s={k / wall if wall > 0 else math.inf:.0f} late={self.late} "
             f"missing={self.missing} safe_samples={self.safe_samples} "
             f"period_p50={s.percentile(0.5) * 1e3:.3f} ms "
             f"period_p99={s.percentile(0.99) * 1e3:.3f} ms period_max={s.max * 1e3:.3f} ms"
             + (self._latency_text() if self.latency.count else "")
             + f" cpu={time.process_time():.2f} s" + note)

    def _latency_text(self) -> str:
        h = self.latency
        return (f" late_on_schedule={self.late_on_schedule}"
                f" command_latency_p50={h.percentile(0.5) * 1e3:.3f} ms "
                f"command_latency_p99={h.percentile(0.99) * 1e3:.3f} ms "
                f"command_latency_max={h.max * 1e3:.3f} ms")

    def _run_lockstep(self) -> int:
        plant, stats, live = self.plant, self.stats, self.live
        guarded, advance, tick, now, has_pending = plant.guarded, plant.advance, stats.tick, \
            time.perf_counter, live.has_pending
        state, wait_command = self._state, self._wait_command
        status_every = self.status_every
        k = 0
        limit = self.samples
        delayed = CommandDelay(self.command_delay).push
        state(0)
        log = self._log
        while (limit is None or k < limit) and self.state != "finalized":
            u = delayed(wait_command(k))
            if self.state != "active":  # inactive: the valve centred, the command ignored
                u = 0.0
                self.safe_samples += 1
            if has_pending():
                live.take_pending()
            tick(now())
            u = guarded(u)
            self.command_applied = 1.0 if plant.limit == NO_LIMIT and self.state == "active" \
                else 0.0
            if plant.limit != self.limit_shown:
                self._limit_episode(k)
            log(k, u)
            advance(u)
            k += 1
            state(k)
            if k % status_every == 0:
                self._status(k)
        return k

    def _limit_episode(self, k: int) -> None:
        """Log a limit becoming active or clearing (stroke.limit_action = hold; the first ten
        episodes, then every hundredth)."""
        limit, self.limit_shown = self.plant.limit, self.plant.limit
        if limit:
            self.limit_episodes += 1
        if not (self.limit_episodes <= 10 or self.limit_episodes % 100 == 0):
            return
        if limit:
            y, v = self.plant.state[:2]
            self.log("warning", f"sample {k}: " + limit_text(
                limit, self.plant.guard_vector, y, v) + " (stroke.limit_action = hold)")
        else:
            self.log("warning", f"sample {k}: clear of every limit again "
                                f"({self.plant.limit_samples} limit samples so far)")

def main(args: list[str] | None = None) -> int:
    """Console-script entry point ``plant_node``."""
    return run_node(PlantNode, PLANT_NODE.node_name, args)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
