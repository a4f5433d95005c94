"""Lab note: count a real-axis study's runs that meet the goal of docs/CONTROLLER.md.

A run meets it with status ok, every bound held and M_e <= FACTOR x (5 um step, 8 um sine and
multisine); counted per law and case where the valve has >= 100 Hz, and per bandwidth bin for
AAPPC (every run). FACTOR is 1 for lockstep, 2 for the realtime timing. Not product code.

    python docs/records/valve_prediction/count_goal.py out/envelope_real_realtime/runs.csv 2
"""
import collections
import csv
import sys

BINS = ((60, 100), (100, 150), (150, 200), (200, 250), (250, 300.1))


def met(row, factor):
    target = (5e-6 if row["scenario"] == "step" else 8e-6) * factor
    return row["status"] == "ok" and row["bounds_held"] == "True" and \
        float(row["M_e"]) <= target


def main(path, factor):
    rows = list(csv.DictReader(open(path)))
    counts = collections.defaultdict(lambda: [0, 0, 0])
    for row in rows:
        if float(row["valve_bandwidth"]) >= 100.0:
            c = counts[(row["controller"], row["sensor_delay"], row["scenario"])]
            c[0] += 1
            c[1] += met(row, factor)
            c[2] += row["status"] != "ok"
    for (law, delay, case), (n, ok, faults) in sorted(counts.items()):
        print(f"{law:>12} sensor delay {delay} {case:>9}: {ok} of {n} meet ({faults} faults)")
    for lo, hi in BINS:
        sel = [r for r in rows if r["controller"] == "aappc"
               and lo <= float(r["valve_bandwidth"]) < hi]
        print(f"aappc {lo}-{hi:.0f} Hz: {sum(met(r, factor) for r in sel)} of {len(sel)}")
    faults = [r for r in rows if r["controller"] == "aappc" and r["status"] != "ok"]
    print(f"aappc faults: {len(faults)}, within 20 ms: "
          f"{sum(float(r['fault_time']) < 0.02 for r in faults)}")


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]))
