"""Controller node ``ppc_controller``: a control law between state, reference and valve.

``ros2 run ppc_controller controller_node --ros-args --params-file config/default.yaml``. Main
entry: :class:`ControllerNode` (one law of :data:`ppc_controller.registry.LAWS`, its parameters
only; per state: reference, parameter changes, front end, ``law.compute``, command, diagnostics;
hosted on the plant's executor in the composed graph). Its loop, faults and exit statuses:
docs/NODES.md, "The controller node"; the laws: docs/CONTROLLER.md.
"""
from __future__ import annotations

import math
import sys
import time

from std_msgs.msg import Float64MultiArray

from axis_common.codec import RawArray
from axis_common.jit import compiled
from axis_common.contract import (COMMAND, PLANT_STATUS, REFERENCE, STATE, first_block_rows,
                                  sample_time_of)
from axis_common.lifecycle import ManagedNode
from axis_common.node_support import (EXIT_FAULT, EXIT_OK, WRITER_DEPTH, PeerError,
                                      peers_matched, run_node, status_qos)
from axis_common.paramspec import ParamError
from axis_common.ros_params import LiveParameters
from axis_common.run_identity import RunIdentity, RunRows
from axis_common.side_work import SLACK
from axis_common.health import TASKS, BoundMonitor, DiagnosticsPublisher
from axis_common.transport import latched_qos, lockstep_qos, wait_acked
from .law import FAULT_NONE, ControllerFault
from .predictor import Predictor, pack as predictor_pack
from .reference_queue import ReferenceQueue
from .velocity import carry_source, law_state, pack_source, warm_up as warm_up_source
from .parameters import CONTROLLER_NODE, node_group
from .valve_compensation import ValveCompensation, pack as valve_pack
from .registry import CONTROLLER_TYPE, LAWS, core_group, diagnostics_contract, make_law
from .switch import Switch
from .hosted import FINISH_S, SLICE_S, HostedController

__all__ = ["ControllerNode", "main", "reference_qos", "REFERENCE_DEPTH"]

#: the command a faulted controller leaves the valve with [V]: centred
SAFE_COMMAND = 0.0
#: keep_last depth of the reference subscription: blocks that may queue between two takes
REFERENCE_DEPTH = 1000
#: a run of lost state samples at least this long [s] is logged on its own (an outage)
OUTAGE_S = 0.02
_I_STATUS_FAULT = PLANT_STATUS.index("fault")
_I_STATUS_FINISHED = PLANT_STATUS.index("finished")
#: positions of the fields the node reads, from the contract by name
_I_Y, _I_V, _I_P1, _I_P2, _I_OK = (STATE.index(f) for f in ("y", "v", "P1", "P2",
                                                              "command_applied"))
_I_K, _I_R, _I_RD, _I_RDD = (REFERENCE.index(f) for f in ("k", "r", "r_dot", "r_ddot"))


def reference_qos(depth: int = REFERENCE_DEPTH):
    """Reliable, transient local: blocks published before this reader matched still arrive."""
    return latched_qos(depth)


def _controller_type(node) -> str:
    """``controller_type`` as given (file, ``-p``) or its default, validated: it selects which
    parameters the node declares."""
    name = CONTROLLER_TYPE.name
    raw = node.get_parameter(name).value if node.has_parameter(name) else CONTROLLER_TYPE.default
    try:
        return CONTROLLER_TYPE.validate(raw)
    except ParamError as exc:
        raise ParamError(f"invalid parameter value for {node.get_fully_qualified_name()}: {exc}"
                         ) from None


class ControllerNode(HostedController, ManagedNode):
    """The controller node (docs/NODES.md, "The controller node")."""

    def __init__(self) -> None:
        super().__init__(CONTROLLER_NODE.node_name)
        controller_type = _controller_type(self)
        group = node_group(controller_type)
        self.live = LiveParameters(self, group, on_change=self._apply, check=self._refusal,
                                   prepare=self._prepare)
        self.core_names = frozenset(core_group(controller_type).names())
        self.law_names = frozenset(LAWS[controller_type].PARAMS.names())  # its own gains
        self._front: tuple | None = None  # (values key, packed front end): _prepare
        self._law_last: tuple | None = None  # (core values, (gains, vector)): _prepare_law
        self.check_overrides(ignore=CONTROLLER_NODE.names())
        values = self.live.values
        self.law = make_law(self._core(values))
        self.law.warm_up()  # the compiled law loaded before the first sample
        self.predictor = Predictor(self._core(values))
        self.valve = ValveCompensation(self._core(values))  # the valve-lag term (off: None)
        self.valve_on = self.valve.on
        self.lead = self.predictor.lead  # samples the law looks ahead (0 or 1)
        self.velocity = pack_source(values)  # the velocity source (measured or estimated)
        self._law_state = compiled(law_state)
        # every kernel of the loop loaded before sample 0 (test_warm_up)
        warm_up_source(self.velocity, self._law_state)
        self.predictor.warm_up()
        self.valve.warm_up()
        self.front = bool(self.predictor.enabled or self.velocity[0])  # between state and law
        self.diagnostics = diagnostics_contract(controller_type)
        self.T = float(values["sample_time"])
        self.batch = int(values["diagnostics_batch"])
        self.input_timeout = float(values["input_timeout"])
        self.cmd_pub = self.create_publisher(Float64MultiArray, COMMAND.name,
                                             lockstep_qos(WRITER_DEPTH))
        self.diag_pub = self.create_publisher(Float64MultiArray, self.diagnostics.name,
                                              lockstep_qos(max(10, WRITER_DEPTH // self.batch)))
        self.health = BoundMonitor(DiagnosticsPublisher(self, TASKS["ppc_controller"],
                                                        lambda: self.run_identity.id),
                                   self.diagnostics.fields, self.law.BOUND_RATIOS,
                                   float(values["diagnostics.margin_warn"]),
                                   round(1.0 / self.T))  # a status per second of samples
        self.state_sub = self.inbox(STATE.name, lockstep_qos(1))
        self.ref_sub = self.inbox(REFERENCE.name, reference_qos())
        self.status_sub = self.inbox(PLANT_STATUS.name, status_qos())
        self.run_identity = RunIdentity(str(values["run_id"]), self)
        warn = self.get_logger().warning
        self.state_rows = RunRows(STATE, self.run_identity, self.state_sub.topic, warn)
        self.ref_rows = RunRows(REFERENCE, self.run_identity, self.ref_sub.topic, warn)
        self.status_rows = RunRows(PLANT_STATUS, self.run_identity, self.status_sub.topic, warn)
        self._bind_run()
        self._nan_row = (math.nan,) * len(self.law.DIAGNOSTICS)
        self.refs = ReferenceQueue(REFERENCE.width, _I_K, (_I_R, _I_RD, _I_RDD))
        self.diag: list[float] = []
        self.diag_rows = 0
        # blocks end after sample k = block_end (mod batch): contract.BLOCK_PHASE
        self.block_end = first_block_rows(self.diagnostics.name, self.batch) - 1
        self.next_k = 0
        self.ignored_unreferenced = 0  # states whose reference never came (_unreferenced)
        self.answered = 0
        self.ignored = 0
        self.not_commanded = 0
        self.skipped = 0
        self.ref_waits = 0
        self.compute_total = 0.0
        self.compute_max = 0.0
        self.final: tuple[int, float] | None = None
        self.hosting = None  # callback-driven on a shared executor (composed): host()
        self._pending: list | None = None  # [values, n, offset, newest] not all answered yet
        self._waiting: tuple[int, float] | None = None  # hosted: (k, since) state k waits
        #: lifecycle: commands only while active; the bumpless start (ppc_controller.switch)
        self.switch = Switch(self, values)
        self.get_logger().info(
            f"{values['controller_type']} controller (T = {self.T * 1e3:g} ms, diagnostics "
            f"every {self.batch} samples): waiting for {self.state_sub.topic} and "
            f"{self.ref_sub.topic}")

    def _bind_run(self) -> None:
        """Output codecs labelled with the run id (again once it is adopted from the plant)."""
        run_id = self.run_identity.id
        self.cmd_codec = RawArray(COMMAND, 1, run_id)
        # by row count: full blocks, and the blocks cut short (BLOCK_PHASE, skips, the end)
        self.diag_codecs = {self.batch: RawArray(self.diagnostics, self.batch, run_id)}

    # -- parameters ---------------------------------------------------------------------
    def _core(self, values: dict) -> dict:
        """The node's values without its transport parameters: the law's value set."""
        return {n: v for n, v in values.items() if n in self.core_names}

    def _refusal(self, values: dict, changed: frozenset) -> str | None:
        """A change the law cannot take in its present state (e.g. bounds the error is
        already outside of): the set request fails with the reason."""
        return self.law.change_refusal(self._core(values), changed) if changed else None

    def _prepare(self, values: dict) -> tuple:
        """A change's designs and packed vectors, made on the side thread (LiveParameters).
        The front end (predictor, valve term, velocity source) reads none of the law's own
        gains: it is packed again only when another value changed."""
        core = self._core(values)
        key = tuple((n, values[n]) for n in sorted(values) if n not in self.law_names)
        front = self._front
        if front is None or front[0] != key:
            front = self._front = (key, (predictor_pack(core), valve_pack(core),
                                         pack_source(values)))
        return (self._prepare_law(core), *(packed.copy() for packed in front[1]))

    def _prepare_law(self, core: dict) -> tuple:
        """The law's ``(gains, vector)`` for ``core``: from the last one prepared, only the
        changed entries (:meth:`LawTable.repack`), or packed whole."""
        last, law = self._law_last, type(self.law)
        if last is None:
            prepared = law.prepare(core, checked=True)
        else:
            changes = {n: v for n, v in core.items() if last[0].get(n) != v}
            prepared = law.TABLE.repack(*last[1], changes, law)
        self._law_last = (core, prepared)
        return prepared

    def _apply(self, values: dict, changed: frozenset, prepared: tuple | None) -> None:
        """Between two samples: swap in what :meth:`_prepare` made (only that)."""
        self.switch.configure(values)
        if not any(n in self.core_names for n in changed):
            return
        if prepared is None:  # _prepare failed: meet its error here
            prepared = self._prepare(values)
        gains, predicted, valve, velocity = prepared
        self.law.adopt(gains)
        self.predictor.adopt(predicted)
        self.valve.adopt(valve)
        self.velocity = carry_source(velocity, self.velocity)
        self.log("info", f"parameter change (revision {self.live.applied_revision}) applied "
                         f"from sample {self.next_k}", "parameter change")

    # -- inputs -------------------------------------------------------------------------
    def _add_references(self, buf: bytes) -> None:
        self.refs.add(*self.ref_rows.rows(buf))

    def _take_references(self) -> None:
        take, add = self.ref_sub.take, self._add_references
        while (buf := take()) is not None:
            add(buf)

    def _reference(self, k: int) -> tuple[float, float, float] | None:
        """Reference of sample ``k``: queued blocks first, then wait (``input_timeout``);
        None once it will not come (:meth:`ReferenceQueue.passed`)."""
        self._take_references()
        ref = self.refs.take(k)
        if ref is not None or self.refs.passed(k):
            return ref
        self.ref_waits += 1
        deadline = time.monotonic() + self.input_timeout
        while ref is None:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                raise self._no_reference(k)
            buf = self.loop.take(self.ref_sub, min(remaining, SLICE_S))
            if buf is None:
                self.check_ok()
                self._plant_present(k)
                continue
            self._add_references(buf)
            self._take_references()
            ref = self.refs.take(k)
            if ref is None and self.refs.passed(k):
                return None  # it will not come: the caller skips the state
        return ref

    def _unreferenced(self, k: int) -> None:
        """State ``k`` whose reference will not come (the reference's history this node got
        starts after it: a node that joined a running graph): not answered, said once."""
        if self.ignored_unreferenced == 0:
            self.log("warning", f"the reference of sample {k + self.lead} will not come "
                                f"(the reference rows that reached this node start at sample "
                                f"{self.refs.oldest()}): the states before are not answered")
        self.ignored_unreferenced += 1
        self.next_k = k + 1

    def _plant_present(self, k: int) -> None:
        """While the state of sample ``k`` waits for its reference: a plant that has left
        (its state was here, now the topic has no publisher) ends the wait, not the
        ``input_timeout`` (test_orphans)."""
        if self.state_sub.publisher_count() == 0:
            raise PeerError(f"the plant left without a final status while sample {k} waited "
                            f"for its reference ({self.state_sub.topic} has no publisher)")

    def _no_reference(self, k: int) -> PeerError:
        return PeerError(f"no reference for sample {k} within {self.input_timeout:g} s "
                         f"(input_timeout): is the reference generator running? "
                         f"{self.ref_sub.topic} has {self.ref_sub.publisher_count()} "
                         f"publisher(s)")

    def _poll_status(self) -> None:
        while (buf := self.status_sub.take()) is not None:
            values, n = self.status_rows.rows(buf)
            w = PLANT_STATUS.width
            for i in range(0, w * n, w):
                if values[i + _I_STATUS_FINISHED] == 1.0 or values[i + _I_STATUS_FAULT] != 0.0:
                    if self.final is None:
                        self.final = (int(values[i]), values[i + _I_STATUS_FAULT])
                        self._final_seen = time.monotonic()

    # -- outputs ------------------------------------------------------------------------
    def _flush_diagnostics(self) -> None:
        if not self.diag_rows:
            return
        if not self.switch.commanding:  # not active: the rows of the law in standby unsent,
            # but the newest: an activation may command its sample at once (Switch: send_now),
            # and then its row is the first commanded one (lost at a batch's end before)
            del self.diag[:-self.diagnostics.width]
            self.diag_rows = 1
            return
        codec = self.diag_codecs.get(self.diag_rows)
        if codec is None:
            codec = self.diag_codecs[self.diag_rows] = RawArray(
                self.diagnostics, self.diag_rows, self.run_identity.id)
        self.diag_pub.publish(codec.encode(self.diag))
        self.health.block(self.diag)
        self.diag.clear()
        self.diag_rows = 0

    def _finish(self, fault: str = "") -> None:
        self._flush_diagnostics()
        self.health.publish(fault)  # the run's last status
        if self.hosting is None:  # hosted: after the plant's loop (Hosting.conclude)
            self._acknowledged()

    def _acknowledged(self) -> None:
        # in slices: a SIGINT or a reader that never acknowledges does not hold the end 5 s
        wait_acked((self.cmd_pub, self.diag_pub, self.health.publisher.pub), 5.0, self.loop.ok)

    def _fault(self, k: int, t: float, fault: ControllerFault, compute_time: float) -> int:
        """A fault: the safe command (0 V, valve centred) for this sample, the fault row in
        the diagnostics (the controller's status), then stop."""
        self.cmd_pub.publish(self.cmd_codec.encode((k, t, SAFE_COMMAND)))
        self.diag.extend((k, t) + self._nan_row + (fault.code, compute_time,
                                                   self.live.applied_revision))
        self.diag_rows += 1
        self._finish(f"controller fault at t = {fault.time:.6f} s: {fault.cause}")
        where = f", chi_{fault.index}" if fault.index else ""
        self.get_logger().error(f"controller fault at t = {fault.time:.6f} s (sample {k}{where}):"
                                f" {fault.cause}; sent the safe command u = {SAFE_COMMAND:g} V "
                                f"for this sample, stopping")
        return EXIT_FAULT

    # -- the loop -----------------------------------------------------------------------
    def run(self) -> int:
        """Separate process: the node's own loop, pulling states (docs/ARCHITECTURE.md)."""
        try:
            return self._run_states()
        finally:
            SLACK.release()  # no loop any more: the side threads run freely

    def _run_states(self) -> int:
        self.autostart(bool(self.live.values["lifecycle.autostart"]))
        loop, state_sub = self.loop, self.state_sub
        take_state, decode_state = state_sub.take, self.state_rows.rows
        last_input = time.monotonic()
        started = False
        while True:
            buf = take_state()
            if buf is None:
                buf = loop.take(state_sub, SLICE_S)
            if buf is None:
                self.check_ok()
                if self.state == "finalized" or self._idle(started, last_input):
                    break
                continue
            arrived = time.perf_counter()
            values, n = decode_state(buf)
            if not started:
                self._adopted_run()
                self._await_readers()
            values, n, newest = self._with_queued(values, n)
            self._pending = [values, n, 0, newest]
            code = self._answer_pending(wait=True)
            if code is not None:
                return code
            # the command is out: the side threads' turn until about when the next state comes
            SLACK.open_until(arrived + self.T)
            if not started:
                started = True
                self.get_logger().info("first state received: running")
            last_input = time.monotonic()
        return self._summary()

    def _answer_pending(self, wait: bool = False) -> int | None:
        """The rows of the pending batch in order (repeated states ignored, a gap logged, the
        newest commanded), in both modes. A row whose reference is not there yet is waited for
        if ``wait`` (the node's own loop, :meth:`_reference`); hosted, where a callback must
        not wait, it stays pending (``_pending`` keeps its offset) until the reference comes.
        None, or the exit status of a fault."""
        values, n, i, newest = self._pending
        w, lead, refs = STATE.width, self.lead, self.refs
        while i < w * n:
            k = int(values[i])
            if k < self.next_k:
                self.ignored += 1
                i += w
                continue
            ref = refs.take(k + lead)
            if ref is None and wait:
                ref = self._reference(k + lead)
            if ref is None and refs.passed(k + lead):
                self._unreferenced(k)
                i += w
                continue
            if ref is None:
                if self._waiting is None or self._waiting[0] != k:
                    self._waiting = (k, time.monotonic())
                    self.ref_waits += 1
                self._pending[2] = i
                return None
            if self._waiting is not None:
                self._waiting = None
            if k > self.next_k:
                self._gap(k)
            code = self._answer(k, values, i, ref, i == newest)
            if code is not None:
                return code
            i += w
        self._pending = None
        return None

    def _with_queued(self, values, n: int) -> tuple:
        """``(values, n, newest)``: the states still queued appended to the taken ones (fallen
        behind, realtime: all are computed, the newest commanded); ``newest`` is the offset of
        the last row that is not a repetition (-1: none)."""
        take_state, decode_state = self.state_sub.take, self.state_rows.rows
        more = take_state()
        if more is not None:
            values = list(values)
            while more is not None:
                extra, m = decode_state(more)
                values.extend(extra)
                n += m
                more = take_state()
        newest, kmax, w = -1, self.next_k - 1, STATE.width
        for i in range(0, w * n, w):
            if values[i] > kmax:
                newest, kmax = i, values[i]
        return values, n, newest

    def _answer(self, k: int, values, i: int, ref, command: bool) -> int | None:
        """Sample ``k`` (state row at ``values[i:]``, its reference ``ref``): pending parameter
        changes, the law, the command (if ``command``: the newest state), then the diagnostics
        row. The per-state body of both modes; None, or the exit status of a fault."""
        t = sample_time_of(k, self.T)
        live, law, now = self.live, self.law, time.perf_counter
        if live.has_pending():
            live.take_pending()
        if self.switch.broken is not None:  # its law faulted in standby: it computes no more
            self.switch.standby(k, None)
            self.next_k = k + 1
            return None
        c0 = now()
        try:
            if self.front:
                u = self._compute_front(k, values, i, ref, command)
            else:
                u = law.compute(t, values[i + _I_Y], values[i + _I_V], values[i + _I_P1],
                                values[i + _I_P2], ref[0], ref[1], ref[2])
        except ControllerFault as fault:
            if not self.switch.commanding:  # standby: this law cannot take over any more
                self.switch.broke(k, fault)
                self.next_k = k + 1
                return None
            return self._fault(k, t, fault, now() - c0)
        if self.valve_on:
            u = self.valve(u)
        dt = now() - c0
        switch = self.switch
        if not switch.commanding:
            switch.standby(k, u)
        elif command:
            if switch.blending:
                u = switch.blend(k, u)
            self.cmd_pub.publish(self.cmd_codec.encode((k, t, u)))
            switch.last = (k, u)
            switch.applied = values[i + _I_OK]  # did the plant apply the command before?
        else:
            self.not_commanded += 1
        # bookkeeping after the command is out
        diag = self.diag
        diag.append(k)
        diag.append(t)
        diag.extend(law.diagnostics)
        diag.append(FAULT_NONE)
        diag.append(dt)
        diag.append(live.applied_revision)
        self.diag_rows += 1
        if self.diag_rows == self.batch or (k - self.block_end) % self.batch == 0:
            self._flush_diagnostics()
        self.next_k = k + 1
        self.answered += 1
        self.compute_total += dt
        if dt > self.compute_max:
            self.compute_max = dt
        return None

    def _adopted_run(self) -> None:
        """After the first state: label the outputs with the plant's run id if adopted; follow
        the plant's lifecycle (ppc_controller.switch)."""
        self.switch.follow_plant()
        if self.run_identity.adopted:
            self._bind_run()
            self.get_logger().info(f"run id {self.run_identity.id} (the plant's)")

    def _compute_front(self, k: int, values, i: int, ref, command: bool = True) -> float:
        """The command of sample ``k`` (state row at ``values[i:]``) through the front end,
        in the order of the compiled loop: the velocity source (:mod:`ppc_controller.velocity`),
        then, with delay compensation, the state predicted for ``t_{k+1}`` and the reference
        of ``k + 1`` (``ref`` is that one; :mod:`ppc_controller.predictor`). A command that
        will not be sent (``command`` false: a newer state is queued) leaves the one in
        flight held."""
        y, v, p1, p2 = self._law_state(self.velocity, values[i + _I_Y], values[i + _I_V],
                                       values[i + _I_P1], values[i + _I_P2])
        if not self.predictor.enabled:
            return self.law.compute(sample_time_of(k, self.T), y, v, p1, p2, *ref)
        y, v, p1, p2 = self.predictor.predict(sample_time_of(k, self.T), y, v, p1, p2,
                                              values[i + _I_OK])
        u = self.law.compute(sample_time_of(k + self.lead, self.T), y, v, p1, p2, *ref)
        if command:
            self.predictor.sent(u)
        else:
            self.predictor.held()
        return u

    def _await_readers(self, timeout_s: float = 1.0) -> None:
        """Before the first command: the node of ``wait_for_subscriber`` (the recorder)
        subscribed, and every discovered reader of ours matched."""
        pubs = (self.cmd_pub, self.diag_pub)
        # the recorder reads the diagnostics (the commands are in the plant's plant_log)
        self.wait_for_subscriber(str(self.live.values["wait_for_subscriber"]),
                                 (self.diag_pub,), 10.0)
        deadline = time.monotonic() + timeout_s
        while not peers_matched(self, pubs, ()) and time.monotonic() < deadline:
            self.loop.spin_for(0.005)

    def _gap(self, k: int) -> None:
        skipped = k - self.next_k
        self.skipped += skipped
        # the first gap, every thousandth sample lost, and each outage of OUTAGE_S or more
        if self.skipped == skipped or self.skipped % 1000 < skipped \
                or skipped * self.T >= OUTAGE_S:
            self.log("warning", f"{skipped} state sample(s) before {k} never arrived "
                                f"({skipped * self.T * 1e3:.1f} ms of samples, "
                                f"{self.skipped} so far); computing sample {k}")

    def _idle(self, started: bool, last_input: float) -> bool:
        """No state for a slice: status, peers, timeouts. True when the run is over."""
        self._poll_status()
        if self.final is not None:
            final_k = self.final[0]
            return self.next_k > final_k or time.monotonic() - self._final_seen > FINISH_S
        if started and self.state_sub.publisher_count() == 0:
            raise PeerError(f"the plant left without a final status after sample "
                            f"{self.next_k - 1} ({self.state_sub.topic} has no publisher)")
        if time.monotonic() - last_input > self.input_timeout:
            what = "state at all" if not started else f"the state of sample {self.next_k}"
            raise PeerError(f"no {what} within {self.input_timeout:g} s (input_timeout): is the "
                            f"plant running? {self.state_sub.topic} has "
                            f"{self.state_sub.publisher_count()} publisher(s)")
        return False

    def _summary(self) -> int:
        self._finish()
        if self.final is None:  # the shutdown transition
            how = f"shut down after sample {self.next_k - 1}"
        else:
            final_k, fault = self.final
            how = (f"plant {'finished' if fault == 0.0 else f'ended with fault {fault:g}'} at "
                   f"sample {final_k}")
        mean = self.compute_total / self.answered if self.answered else math.nan
        self.get_logger().info(
            f"{how}: answered {self.answered} states (ignored {self.ignored} repeated, "
            f"{self.skipped} never arrived, {self.not_commanded} computed while a newer one "
            f"was queued, so not commanded), waited for the reference {self.ref_waits} times, "
            f"compute time mean {mean * 1e6:.1f} us max {self.compute_max * 1e6:.1f} us, "
            f"{self.live.revision} parameter change(s); cpu={time.process_time():.2f} s"
            + self._learned()
            + (f"; node clock (use_sim_time) {self.get_clock().now().nanoseconds * 1e-9:.3f} s"
               if self.get_parameter("use_sim_time").value else ""))
        return EXIT_OK

    def _learned(self) -> str:
        """The delay compensation's estimates for the summary line (none when it is off)."""
        if not self.predictor.enabled:
            return ""
        learned = self.predictor.estimates()
        return (f"; delay compensation learned load force {learned['load_force']:.6g} N, "
                f"flow scale {learned['flow_scale']:.6g}")

    # -- lifecycle (ppc_controller.switch) ----------------------------------------------
    def refusal(self, transition: str) -> str | None:
        return self.switch.refusal(transition)

    def entered(self, transition: str, previous: str) -> None:
        self.switch.entered(transition)

    def keep_diagnostics_after(self, j: int) -> None:
        """Lifecycle: the diagnostics rows gathered so far are sent now (deactivated: they are
        of commanded samples) if ``j`` is None, else only those after sample ``j`` are kept
        (activated: the standby rows of samples another controller did not command)."""
        if j is None:
            self._flush_diagnostics()
            return
        w = self.diagnostics.width
        kept = [self.diag[i:i + w] for i in range(0, len(self.diag), w) if self.diag[i] > j]
        self.diag[:] = [x for row in kept for x in row]
        self.diag_rows = len(kept)

    def send_now(self, k: int, u: float) -> None:
        """Activated during a run: the command of the newest state answered in standby,
        sent at once (lockstep: the plant is waiting for it)."""
        self.cmd_pub.publish(self.cmd_codec.encode((k, sample_time_of(k, self.T), u)))

def main(args: list[str] | None = None) -> int:
    """Console-script entry point ``controller_node``."""
    return run_node(ControllerNode, CONTROLLER_NODE.node_name, args)


if __name__ == "__main__":
    sys.exit(main(sys.argv))
