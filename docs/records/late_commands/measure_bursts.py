"""Lab note: bursts of late commands in the in-process loop, with and without command_applied.

AAPPC on the sine case with the realtime timing (command_delay 1, delay_compensation 1), 8 s;
bursts of BURST late commands (the valve holds the last command applied) over SHARE of the
samples, seeds 1-10. "flagged": the next state's command_applied says so (the product);
"unflagged": it stays 1 (the predictor then learns from the held steps, as before the flag).
Prints each run's outcome and the counts. Not product code; docs/CONTROLLER.md quotes it.

    python docs/records/late_commands/measure_bursts.py     # after: source scripts/env.sh
"""
import numpy as np

from axis_offline.closed_loop import RING_APPLIED, RING_FIFO
from axis_offline.simulation import loop_run
from axis_runtime.config import resolve
from ppc_controller.predictor import PREDICTOR_VECTOR

SHARE, BURST, SECONDS, SEEDS = 0.05, 20, 8.0, range(1, 11)
SCALE = PREDICTOR_VECTOR.index("flow_scale")


def run(seed: int, flag: bool) -> str:
    cfg = resolve("default", sets=["hydraulic_plant/command_delay=1",
                                   "ppc_controller/delay_compensation=1"], scenario="sine")
    loop = loop_run(cfg, SECONDS)
    rng = np.random.default_rng(seed)
    left, mark = 0, False
    for k in range(int(round(SECONDS / cfg.controller["sample_time"]))):
        before = loop.ring[RING_FIFO]
        _rows, fault = loop.advance(k + 1, record=False)
        if fault is not None:
            return f"fault at {k * 5e-4:.3f} s (flow scale {loop.predictor[SCALE]:.3f})"
        if mark and flag:
            loop.ring[RING_APPLIED] = 0.0
        mark = False
        if left == 0 and rng.random() < SHARE / BURST:
            left = BURST
        if left:
            loop.ring[RING_FIFO] = before
            mark, left = True, left - 1
    return f"ok (flow scale {loop.predictor[SCALE]:.3f})"


if __name__ == "__main__":
    held = {}
    for flag in (True, False):
        outcomes = [run(seed, flag) for seed in SEEDS]
        held[flag] = sum(o.startswith("ok") for o in outcomes)
        for seed, outcome in zip(SEEDS, outcomes):
            print(f"{'flagged' if flag else 'unflagged'} seed {seed}: {outcome}")
    print(f"every bound held: {held[True]} of {len(SEEDS)} flagged, {held[False]} of "
          f"{len(SEEDS)} unflagged")
