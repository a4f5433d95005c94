"""Test node: publishes the graph's topics in contract shape, as the real nodes would.

Per sample ``k`` (``t = k T``), in the order of the lockstep graph: the reference batch of rows
``k .. k+B-1`` when ``k % B == 0`` (published ahead, as the reference generator does), the state
row ``k``, the valve command ``k``, the diagnostics batch ending at ``k`` (``B`` rows), the
sample clock every ``clock_divider`` samples and ``plant_status`` every ``status_every``
samples; the last status has ``finished = 1``. The topics are the contract's relative names in
``--namespace`` (default ``/axis``: ``/axis/state``, ..., ``/axis/sample_clock``), ``/clock``
as well with ``--global-clock``. Messages are encoded with :mod:`axis_common.codec` and
published as bytes, as the nodes do; publishers use the graph's QoS (``lockstep_qos(10)``:
reliable, volatile, keep_last 10).

Sources of the numbers (:func:`sample_rows`):

* ``sim``: the in-process closed loop (``axis_offline.simulation.simulate``) of the default
  configuration with ``duration = samples * T``: what a lockstep run of the nodes publishes;
* ``synthetic``: field ``j`` of sample ``k`` is ``k + j / 1000`` (``k`` and ``t`` exact), any
  number of samples, no simulation.

Usage: ``contract_publisher.py --samples N [--source sim|synthetic] [--rate HZ (0 = as fast as
possible)] [--namespace NS] [--global-clock] [--wait-subscribers S] [--counts FILE.json]``.
Waits until every publisher of a recorded topic has a matched subscription (the recorder),
prints ``PUBLISHING``, publishes, prints ``K <k>`` every 100 samples and ``DONE <json counts>``
(counts keyed by fully qualified topic) at the end; SIGINT stops early (counts still printed).
"""
from __future__ import annotations

import argparse
import json
import signal
import sys
import time
from pathlib import Path

import numpy as np

from axis_common import contract
from axis_common.contract import (CLOCK_TOPIC, COMMAND, PLANT_STATUS, REFERENCE, SAMPLE_CLOCK,
                                  STATE)

SAMPLE_TIME = 5e-4
ACK_WAIT_S = 5.0  #: the longest wait for the acknowledgements of one writer (the plant's)
#: The law fields of the AAPPC diagnostics row, for when ppc_controller.registry is missing.
_AAPPC_DIAGNOSTICS = tuple((n, "") for n in (
    "u", "u_unsaturated", "z1", "z2", "z3", "chi1", "chi2", "chi3", "Phi1", "Phi2", "Phi3",
    "theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "alpha1", "alpha2", "alpha1f",
    "alpha2f", "eps1", "eps2"))


def diagnostics_contract(controller_type: str = "aappc") -> contract.ArrayContract:
    """The diagnostics layout of ``controller_type`` (``ppc_controller.registry``; without it,
    the AAPPC layout built by ``axis_common.contract.diagnostics_contract``)."""
    try:
        from ppc_controller.registry import diagnostics_contract as law_contract
    except ImportError:
        return contract.diagnostics_contract(_AAPPC_DIAGNOSTICS)
    return law_contract(controller_type)


DIAGNOSTICS = diagnostics_contract()
ARRAYS = (STATE, REFERENCE, COMMAND, DIAGNOSTICS, PLANT_STATUS)


def sim_config(samples: int):
    """The configuration a ``sim`` stream comes from (default preset, step, duration)."""
    from axis_runtime.config import resolve

    return resolve("default", None, [f"duration={samples * SAMPLE_TIME!r}"])


def sample_rows(source: str, samples: int) -> dict[str, np.ndarray]:
    """``{relative topic name: rows x fields}`` for k = 0 .. samples-1 of STATE, REFERENCE,
    COMMAND, DIAGNOSTICS (one row per sample, contract field order)."""
    k = np.arange(samples, dtype=float)
    t = k * SAMPLE_TIME  # == contract.sample_time_of(k, T) element by element
    out = {}
    if source == "synthetic":
        for c in (STATE, REFERENCE, COMMAND, DIAGNOSTICS):
            rows = k[:, None] + np.arange(c.width)[None, :] / 1000.0
            rows[:, 0], rows[:, 1] = k, t
            out[c.name] = rows
        return out
    from axis_offline.simulation import simulate

    cfg = sim_config(samples)
    res = simulate(cfg, samples * SAMPLE_TIME)
    cols = dict(res.columns, k=k, fault=np.zeros(samples), compute_time=np.zeros(samples),
                param_revision=np.zeros(samples), command_applied=np.ones(samples))
    for c in (STATE, REFERENCE, COMMAND, DIAGNOSTICS):
        out[c.name] = np.column_stack([cols[f] for f in c.fields])
    return out


def status_row(k: int, finished: bool) -> list[float]:
    values = dict(k=k, t=k * SAMPLE_TIME, late_commands=0, missing_commands=0,
                  period_p50=SAMPLE_TIME, period_p99=SAMPLE_TIME, period_max=SAMPLE_TIME,
                  fault=0, finished=1.0 if finished else 0.0, states_published=k + 1,
                  param_revision=0, safe_samples=0, limit_samples=0)
    return PLANT_STATUS.row(values)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--source", choices=("sim", "synthetic"), default="synthetic")
    ap.add_argument("--rate", type=float, default=0.0, help="samples/s; 0 = unpaced")
    ap.add_argument("--batch", type=int, default=10, help="rows per reference/diagnostics msg")
    ap.add_argument("--clock-divider", type=int, default=10)
    ap.add_argument("--status-every", type=int, default=500)
    ap.add_argument("--namespace", default=contract.DEFAULT_NAMESPACE)
    ap.add_argument("--global-clock", action="store_true", help="also publish /clock")
    ap.add_argument("--wait-subscribers", type=float, default=20.0)
    ap.add_argument("--depth", type=int, default=10, help="publishers' keep_last depth")
    ap.add_argument("--counts", default="")
    args, ros_args = ap.parse_known_args(argv)

    import rclpy
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from axis_common.codec import RawArray, encode_clock
    from axis_common.transport import lockstep_qos

    rows = sample_rows(args.source, args.samples)
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    ns = contract.normalize_namespace(args.namespace)
    node = Node("contract_publisher", namespace=ns or "/")
    qos = lockstep_qos(args.depth)
    pubs = {c.name: node.create_publisher(Float64MultiArray, c.name, qos) for c in ARRAYS}
    pubs[SAMPLE_CLOCK] = node.create_publisher(Clock, SAMPLE_CLOCK, qos)
    waited = list(pubs.values())
    if args.global_clock:
        pubs[CLOCK_TOPIC] = node.create_publisher(Clock, CLOCK_TOPIC, qos)
    deadline = time.monotonic() + args.wait_subscribers
    while any(p.get_subscription_count() < 1 for p in waited):
        if time.monotonic() > deadline:
            print("NO SUBSCRIBERS", flush=True)
            return 3
        time.sleep(0.02)
    time.sleep(0.2)  # let the DDS readers finish matching
    counts = {name: 0 for name in pubs}
    codecs: dict = {}
    B = args.batch

    def publish(name, data: bytes):
        pubs[name].publish(data)  # serialized bytes: published as they are
        counts[name] += 1

    def publish_rows(c, block):
        codec = codecs.get((c.name, len(block)))
        if codec is None:
            codec = codecs[(c.name, len(block))] = RawArray(c, len(block))
        publish(c.name, codec.encode(block.ravel().tolist()))

    def publish_clock(ns_time: int):
        publish(SAMPLE_CLOCK, encode_clock(ns_time))
        if args.global_clock:
            publish(CLOCK_TOPIC, encode_clock(ns_time))

    print("PUBLISHING", flush=True)
    n = args.samples
    ref, st, cmd, diag = (rows[c.name] for c in (REFERENCE, STATE, COMMAND, DIAGNOSTICS))
    t_start = time.perf_counter()
    last_k = -1
    for k in range(n):
        if stop:
            break
        if args.rate > 0:
            target = t_start + k / args.rate
            delay = target - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        if k % B == 0:
            publish_rows(REFERENCE, ref[k:k + B])
        publish_rows(STATE, st[k:k + 1])
        publish_rows(COMMAND, cmd[k:k + 1])
        if (k + 1) % B == 0 or k == n - 1:
            publish_rows(DIAGNOSTICS, diag[k - k % B:k + 1])
        if k % args.clock_divider == 0:
            publish_clock(int(round(k * SAMPLE_TIME * 1e9)))
        last_k = k
        if k == n - 1 or (k + 1) % args.status_every == 0:
            publish_rows(PLANT_STATUS, np.asarray([status_row(k, finished=k == n - 1)]))
        if k % 100 == 0:
            print(f"K {k}", flush=True)
    elapsed = time.perf_counter() - t_start
    result = {"counts": {contract.qualify(name, ns): v for name, v in counts.items()},
              "samples": last_k + 1, "elapsed": elapsed}
    if args.counts:
        Path(args.counts).write_text(json.dumps(result))
    print("DONE " + json.dumps(result), flush=True)
    # every reliable writer delivered to its readers before it goes away, as the plant waits
    # (up to ACK_WAIT_S for each writer): a reader that matched late or stalled (a loaded
    # machine) still gets what the writer's history holds. A fixed 0.3 s sleep here once lost
    # every plant_status message of a round trip; then 5 s for all writers together did too,
    # the earlier writers' waits having used it up before plant_status, whose reader had not
    # matched yet (discovery is per side: a writer can match a reader before that reader has
    # matched it). A writer not acknowledged in its time (a killed reader never acks) ends
    # the waiting: the others would wait for the same reader.
    from rclpy.duration import Duration

    for pub in pubs.values():
        if not pub.wait_for_all_acked(Duration(seconds=ACK_WAIT_S)):
            break
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
