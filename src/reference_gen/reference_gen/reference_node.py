"""Reference node ``reference_gen``: the reference command r, r', r'' ahead of the plant.

``ros2 run reference_gen reference_node --ros-args --params-file config/default.yaml``. Main
entry: :class:`ReferenceNode` (blocks of ``reference_batch`` rows, ``lead_samples`` ahead of the
plant's ``sample_clock``; hosted on the plant's executor in the composed graph). Pacing, the lead
of a parameter change and the exit statuses: docs/NODES.md, "The reference node". A live change
goes through the C2 transition of ``ReferenceGenerator.transition_to`` (a change that comes
during one waits for its end; one whose transition cannot keep the limits is refused when it is
set): docs/ARCHITECTURE.md, "Transitions and limits".
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from axis_common.codec import RawArray, clock_sample, decode_clock_ns
from axis_common.contract import PLANT_STATUS, SAMPLE_CLOCK, STATE
from axis_common.contract import REFERENCE as REFERENCE_TOPIC
from axis_common.health import TASKS, DiagnosticsPublisher, reference_health
from axis_common.hosting import Hosting
from axis_common.node_support import (EXIT_OK, WRITER_DEPTH, NodeBase, PeerError, ReadyGate,
                                      run_node, status_qos)
from axis_common.paramspec import ParamError
from axis_common.side_work import SLACK
from axis_common.ros_params import LiveParameters
from axis_common.run_identity import RunIdentity, RunRows, check_single_publisher
from axis_common.transport import latched_qos, lockstep_qos, wait_acked
from .parameters import REFERENCE, REFERENCE_NODE
from .signals import ReferenceGenerator, transition_duration

__all__ = ["ReferenceNode", "main", "publisher_depth"]

_SLICE_S = 0.1            # longest single wait
_RUN_ID_WAIT_S = 5.0  # no run_id given: how long to wait for the plant's (its status)
_STATE_READ_PERIOD = 5e-3  # follow = state: read the queued states at most this often
_I_FAULT = PLANT_STATUS.index("fault")
_I_FINISHED = PLANT_STATUS.index("finished")
_I_K, _I_T, _I_REVISION = (REFERENCE_TOPIC.index(n) for n in ("k", "t", "param_revision"))
_I_SIGNAL = [REFERENCE_TOPIC.index(n) for n in ("r", "r_dot", "r_ddot")]  # ReferenceGenerator.block


#: samples of blocks the reference's writer keeps for a reader that stalls (5 s at 2 kHz):
#: a reliable writer whose history is all unacknowledged waits, so a controller paused
#: longer than the history stalled the generator (1.5 s against 1 s: the plant then outran
#: the published reference, in one realtime fault case of a clean-clone run)
HISTORY_SAMPLES = 5 * WRITER_DEPTH


def publisher_depth(lead_samples: int, batch: int) -> int:
    """History depth of the reference publisher: the lead twice over plus margin, and at least
    :data:`HISTORY_SAMPLES` of blocks for a subscriber that falls behind."""
    return max(2 * math.ceil((lead_samples + batch) / batch) + 10,
               math.ceil(HISTORY_SAMPLES / batch))


class ReferenceNode(NodeBase):
    """The reference node (docs/NODES.md, "The reference node")."""

    def __init__(self) -> None:
        super().__init__(REFERENCE_NODE.node_name)
        self.live = LiveParameters(self, REFERENCE_NODE, on_change=self._apply,
                                   prepare=self._prepare)
        self.check_overrides()
        values = self.live.values
        self.gen = ReferenceGenerator(REFERENCE.select(values))
        self.gen.warm_up()  # the compiled reference loaded before the first sample
        # runs before LiveParameters' check (rclpy calls the newest on-set callback first)
        self.add_on_set_parameters_callback(self._check_transition)
        self.T = float(values["sample_time"])
        self.lead = int(values["lead_samples"])
        self.batch = int(values["reference_batch"])
        self.follow = str(values["follow"])
        qos = latched_qos(publisher_depth(self.lead, self.batch))
        self.pub = self.create_publisher(Float64MultiArray, REFERENCE_TOPIC.name, qos)
        if self.follow == "state":
            self.progress_sub = self.inbox(STATE.name, lockstep_qos(1000))
        else:
            self.progress_sub = self.inbox(SAMPLE_CLOCK, lockstep_qos(100), Clock)
        self.status_sub = self.inbox(PLANT_STATUS.name, status_qos())
        self.run_identity = RunIdentity(str(values["run_id"]), self)
        warn = self.get_logger().warning
        self.status_rows = RunRows(PLANT_STATUS, self.run_identity, self.status_sub.topic, warn)
        self.state_rows = RunRows(STATE, self.run_identity, self.progress_sub.topic, warn)
        self.codec = RawArray(REFERENCE_TOPIC, self.batch, self.run_identity.id)
        self.rows = np.empty((self.batch, REFERENCE_TOPIC.width))  # one block, reused
        self.k_offsets = np.arange(self.batch, dtype=float)
        self.next_k = 0
        self.progress = -1
        self.blocks = 0
        self.started = False
        self._warned = False
        self.overruns = 0  # the plant ahead of the published reference, since the last status
        self.health = DiagnosticsPublisher(self, TASKS["reference_gen"],
                                           lambda: self.run_identity.id)
        self.status_every = max(1, round(1.0 / self.T))  # a status per second of samples
        self.next_status = 0
        self.hosting = None  # callback-driven on a shared executor (composed): host()
        self.get_logger().info(
            f"scenario {values['scenario']}: blocks of {self.batch} samples, {self.lead} "
            f"samples ahead of the plant (following {self.follow})")

    # -- parameters ---------------------------------------------------------------------
    def _prepare(self, values: dict):
        """The new generator and its transition's duration, made on the side thread."""
        return self.gen.prepare(REFERENCE.select(values))

    def _apply(self, values: dict, changed: frozenset, prepared) -> None:
        if any(n in REFERENCE for n in changed):
            k0 = self.next_k
            self.gen = self.gen.transition_to(REFERENCE.select(values), k0, prepared)
            if self.gen.transition is None:
                how = "the reference signal is unchanged"
            else:
                how = (f"smooth transition of {self.gen.transition_time:.6g} s, the new "
                       f"reference alone from sample {self.gen.settled_from}")
            self.log("info", f"parameter change (revision {self.live.applied_revision}) "
                             f"applied from sample {k0} (published ahead up to "
                             f"{k0 - 1} with the previous values): {how}", "parameter change")

    def _check_transition(self, parameters) -> SetParametersResult:
        """On-set: refuse a reference change whose transition cannot keep the limits (the
        values themselves are LiveParameters' to check). The change starts from the running
        generator's target, or from the accepted values still pending (taken meanwhile)."""
        SLACK.wait()  # on the side thread: in the loop's slack (axis_common.side_work)
        changes = {p.name: p.value for p in parameters if p.name in REFERENCE}
        if changes:
            running = REFERENCE.select(self.live.values)
            try:
                new = REFERENCE.merged(running, changes)
            except ParamError:
                return SetParametersResult(successful=True)  # LiveParameters says why
            try:
                for old in (self.gen.params, running):
                    transition_duration(old, new)
            except ParamError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    # -- progress -----------------------------------------------------------------------
    def _progress_of(self, buf: bytes) -> int:
        """Sample index a sample clock (or state) message reports, -1 if unreadable."""
        if self.follow == "state":
            values, n = self.state_rows.rows(buf)
            return int(values[STATE.width * (n - 1)]) if n else -1
        ns = decode_clock_ns(buf)
        return -1 if ns is None else clock_sample(ns, self.T)

    def _final_status(self) -> bool:
        finished = False
        width = PLANT_STATUS.width
        while (buf := self.status_sub.take()) is not None:
            values, n = self.status_rows.rows(buf)
            for i in range(0, width * n, width):
                if values[i + _I_FINISHED] == 1.0 or values[i + _I_FAULT] != 0.0:
                    finished = True
        return finished

    def _learn_run(self, timeout_s: float = _RUN_ID_WAIT_S) -> None:
        """No ``run_id`` given: adopt the plant's (from its ``plant_status``, which it sends
        before it waits for its peers, latched; or already from a state) before the first
        block goes out, and label the blocks with it."""
        deadline = time.monotonic() + timeout_s
        while not self.run_identity.known:
            buf = self.loop.take(self.status_sub, 0.05)
            if buf is not None:
                self.status_rows.rows(buf)
            elif time.monotonic() >= deadline:
                raise self._no_run_id(timeout_s)
        self._label_blocks()

    def _no_run_id(self, timeout_s: float) -> PeerError:
        return PeerError(f"no run id: run_id is empty and no plant_status arrived on "
                         f"{self.status_sub.topic} within {timeout_s:g} s")

    def _label_blocks(self) -> None:
        """Label the blocks with the run id (the plant's, once adopted)."""
        if self.codec.run_id != self.run_identity.id:
            self.codec = RawArray(REFERENCE_TOPIC, self.batch, self.run_identity.id)
            self.get_logger().info(f"run id {self.run_identity.id} (the plant's)")

    # -- publishing ---------------------------------------------------------------------
    def _publish_until(self, target: int) -> None:
        """Publish whole blocks until sample ``target`` is out."""
        if self.live.has_pending() and self.next_k >= self.gen.settled_from:
            self.live.take_pending()  # from the next block (sample self.next_k); not while a
            # transition runs: a change during one waits for its end (transition_to)
        block, rows = self.gen.block, self.rows
        publish, encode = self.pub.publish, self.codec.encode_doubles
        rows[:, _I_REVISION] = self.live.applied_revision
        while self.next_k <= target:
            k0 = self.next_k
            rows[:, _I_K] = self.k_offsets + k0
            rows[:, _I_T] = rows[:, _I_K] * self.T  # sample_time_of, element by element
            rows[:, _I_SIGNAL] = block(k0, self.batch)
            publish(encode(rows.astype("<f8", copy=False).tobytes()))
            self.next_k += self.batch
            self.blocks += 1
        if self.next_k >= self.next_status:
            self._diagnose()
            self.next_status = (self.next_k // self.status_every + 1) * self.status_every

    def _diagnose(self) -> None:
        """The node's status on /diagnostics (axis_common.health.reference_health)."""
        values = self.live.values
        self.health.publish(reference_health(
            str(values["scenario"]), self.next_k - 1, self.progress, self.overruns,
            self.gen.settled_from, self.live.applied_revision, max(self.progress, 0) * self.T),
            max(self.progress, 0) * self.T)
        self.overruns = 0

    def _read_progress(self, buf) -> int:
        """The newest sample of ``buf`` and of every progress message still queued (-1: none);
        the node's progress follows it (warning once if the plant ran ahead of the lead)."""
        sub = self.progress_sub
        newest = -1
        while buf is not None:
            newest = max(newest, self._progress_of(buf))
            buf = sub.take()
        if newest >= 0:
            # the plant at a sample whose reference is not out yet: the controller waits for
            # it (lockstep) or commands late (realtime). Not "advanced more than the lead
            # since the last read": whole blocks go out, up to reference_batch - 1 beyond it
            overran = self.started and newest >= self.next_k
            self.overruns += overran
            if overran and not self._warned:
                self._warned = True  # this node was not scheduled for a while (shared cores)
                self.log(
                    "warning", f"the plant reached sample {newest} before its reference was "
                    f"published ({newest - self.progress} samples since the last read, "
                    f"lead_samples = {self.lead}): the controller had to wait for the "
                    f"reference (a larger lead_samples avoids that)")
            self.progress = max(self.progress, newest)
        return newest

    def _started_log(self, newest: int) -> None:
        self.started = True
        self.get_logger().info(f"the plant started (sample {newest}): publishing")

    def _check_plant(self, newest: int) -> None:
        """No progress this time: has the plant gone without a final status?"""
        sub = self.progress_sub
        if self.progress >= 0 and newest < 0 and sub.publisher_count() == 0:
            raise PeerError(f"the plant left without a final status after sample "
                            f"{self.progress} ({sub.topic} has no publisher)")

    def run(self) -> int:
        """Separate process: the node's own loop (docs/NODES.md, "The reference node")."""
        loop, sub = self.loop, self.progress_sub
        while True:
            buf = loop.take(sub, _SLICE_S)
            self.check_ok()
            if self.follow != "state":  # a Clock carries no run id: one publisher only
                check_single_publisher(self, sub.topic, sub.publisher_count())
            if buf is not None and self.follow == "state":
                loop.drain(sub)  # every state that came while this node slept
            newest = self._read_progress(buf)
            if not self.started and newest >= 0:
                self._learn_run()
                self.wait_for_subscriber(str(self.live.values["wait_for_subscriber"]),
                                         (self.pub,), 10.0)
                self._started_log(newest)
            if self.started:
                self._publish_until(max(self.progress, 0) + self.lead)
            if self._final_status():
                return self._finish()
            self._check_plant(newest)
            if self.follow == "state" and newest >= 0:
                time.sleep(_STATE_READ_PERIOD)

    def _acknowledged(self) -> None:
        # in slices: a SIGINT is not held 2 s
        wait_acked((self.pub, self.health.pub), 2.0, self.loop.ok)

    def _finish(self) -> int:
        self._diagnose()  # the last status
        if self.hosting is None:  # hosted: after the plant's loop (Hosting.conclude)
            self._acknowledged()
        self.get_logger().info(f"plant finished at or after sample {self.progress}: published "
                               f"{self.next_k} samples in {self.blocks} blocks; "
                               f"cpu={time.process_time():.2f} s")
        return EXIT_OK

    # -- hosted on the plant's executor (composed graph) --------------------------------
    def host(self) -> Hosting:
        """From now on callback-driven, on the executor the plant's loop spins
        (:mod:`axis_common.hosting`): one iteration of :meth:`run` in the callback of each
        progress (sample clock or state) and status message, without its waits: the run id
        and the recorder's subscription are asked for again at every event and tick until
        they are there (``_learn_run``'s 5 s and the 10 s of ``wait_for_subscriber`` hold)."""
        self._gate = ReadyGate(self, str(self.live.values["wait_for_subscriber"]), (self.pub,),
                               10.0)
        self._run_by: float | None = None  # deadline for the plant's run id
        self._first = -1  # the first sample seen (for the start-up log)
        self.hosting = Hosting(self, ((self.progress_sub, self._serve),
                                      (self.status_sub, self._serve)),
                               self._tick, _SLICE_S, self._acknowledged)
        self.hosting.kick(self._serve)  # what was queued before
        return self.hosting

    def _serve(self, tick: bool = False) -> int | None:
        """Hosted: :meth:`run`'s iteration on what is queued, never waiting."""
        sub = self.progress_sub
        buf = sub.take()
        if self.follow != "state" and (buf is not None or tick):
            check_single_publisher(self, sub.topic, sub.publisher_count())
        newest = self._read_progress(buf)
        if self._first < 0 <= newest:
            self._first = newest
        if not self.started and self._first >= 0 and self._ready_to_start():
            self._started_log(self._first)
        if self.started:
            self._publish_until(max(self.progress, 0) + self.lead)
        if self._final_status():
            return self._finish()
        if tick:
            self._check_plant(newest)
        return None

    def _ready_to_start(self) -> bool:
        """``_learn_run`` and ``wait_for_subscriber`` as questions: the run id (from a status
        of the plant, within 5 s of its first sample), then the recorder subscribed."""
        if not self.run_identity.known:
            while (buf := self.status_sub.take()) is not None and not self.run_identity.known:
                self.status_rows.rows(buf)
        if not self.run_identity.known:
            now = time.monotonic()
            self._run_by = self._run_by or now + _RUN_ID_WAIT_S
            if now >= self._run_by:
                raise self._no_run_id(_RUN_ID_WAIT_S)
            return False
        self._label_blocks()
        return self._gate.ready()

    def _tick(self) -> int | None:
        """Hosted, every ``_SLICE_S``: the start-up questions, the final status, a vanished
        plant (what :meth:`run` does when no progress came within a slice)."""
        self.check_ok()
        return self._serve(tick=True)


def main(args: list[str] | None = None) -> int:
    """Console-script entry point ``reference_node``."""
    return run_node(ReferenceNode, REFERENCE_NODE.node_name, args)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
