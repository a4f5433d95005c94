"""Regenerate the reproduction study: docs/REPRODUCTION.md and docs/figures/ (PNG and SVG).

    scripts/reproduce.sh [--duration 40] [--jobs 2] [--out out/reproduce] [--[no-]progress]

Main entry: :func:`main`. Which runs it makes (every law on both cases, the paper preset, each
departure from the printed values put back): docs/OFFLINE.md, "Reports and figures".
"""
from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from pathlib import Path

from axis_runtime.config import NODE_GROUPS, resolve
from axis_offline.figures import case_figures, law_comparison_figure, markdown, save_figure
from axis_offline.report import progress_bar
from axis_offline.robust_tune import adopted
from ppc_controller.aappc import AAPPC_PARAMS
from ppc_controller.registry import LAWS, law_class
from axis_offline.simulation import simulate, write_outputs
from axis_runtime.cli import Parser, real, whole

CASES = (("step", "Case 1 (step-like)", 3), ("sine", "Case 2 (sine-like)", 10))
#: The laws of the paper's own study (its Figs. 3-16 and printed values); every law of
#: ``LAWS`` is run and tabulated.
PAPER_LAWS = ("aappc", "aac")
#: The paper's reported steady-state tracking error (Section 4), metres.
PAPER_ERROR = {("step", "aappc"): 1e-6, ("step", "aac"): 2e-6, ("sine", "aappc"): 2e-6}
TARGET = {"step": 2e-6, "sine": 3e-6}
#: From the printed parameters to the first working point (the four changes below, found by
#: writing the law out in SI at 0.5 ms; docs/CONTROLLER.md), one change at a time (cumulative).
PATH = (
    ("gain_scaling = z (gains act on z_i, not chi_i)", ["ppc_controller/gain_scaling=z"]),
    ("filter_error_feedback = none (break the algebraic loop)", ["ppc_controller/filter_error_feedback=none"]),
    ("Gamma_55 = 0 (no leakage adaptation)", ["ppc_controller/adaptation_rate_5=0.0"]),
    ("Phi_1 four times looser (0.4 -> 0.2 mm)",
     ["ppc_controller/phi1_initial=0.0004", "ppc_controller/phi1_final=0.0002"]),
)


def _run(job):
    key, preset, sets, scenario, controller, duration, out = job
    result = simulate(resolve(preset, None, sets, scenario, controller), duration)
    if out:
        write_outputs(result, out)
    return key, result


def deviations() -> list[tuple[str, list[str]]]:
    """Groups of controller parameters whose default differs from the printed value."""
    groups: dict[str, list[str]] = {}
    for spec in AAPPC_PARAMS.specs:
        paper = spec.value_for("paper")
        if paper != spec.default and not spec.gap:
            label = spec.name.rsplit("_", 1)[0] if spec.name.startswith("phi") else spec.name
            groups.setdefault(label, []).append(f"ppc_controller/{spec.name}={paper!r}")
    return list(groups.items())


def _g3(c):
    """G_3 = beta_e (1/V_1 + 1/V_2) zeta_3 (Eq. 9) with the default plant's constants."""
    p = resolve().plant
    area, m, beta = p["piston_area"], p["load_mass"], p["bulk_modulus"]
    v1 = p["chamber1_volume"] + area * c["y"]
    v2 = p["chamber2_volume"] - area * c["y"]
    return beta * (1 / v1 + 1 / v2) * area * (c["P1"] - c["P2"]) / m


def um(x) -> str:
    return "fault" if x is None else f"{x * 1e6:.3f}"


def main(argv=None) -> int:
    ap = Parser(prog="reproduce.sh", description=__doc__.split("\n")[0])
    ap.add_argument("--duration", type=real, default=40.0)
    ap.add_argument("--jobs", type=whole, default=2)
    ap.add_argument("--out", default="out/reproduce")
    ap.add_argument("--docs", default="docs")
    ap.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                    help="progress bar on stderr (runs, figures, ETA); default: only when "
                    "stderr is a terminal")
    args = ap.parse_args(argv)
    out, docs = Path(args.out), Path(args.docs)
    jobs = []
    for scenario, _, _ in CASES:
        for controller in LAWS:
            jobs.append(((scenario, controller, "default"), "default", [], scenario, controller,
                         args.duration, out / f"{scenario}_{controller}"))
            jobs.append(((scenario, controller, "paper"), "paper", [], scenario, controller,
                         args.duration, None))
            jobs.append(((scenario, controller, "delay1"), "default",
                         ["hydraulic_plant/command_delay=1"], scenario, controller,
                         args.duration, None))
            jobs.append(((scenario, controller, "delay1c"), "default",
                         ["hydraulic_plant/command_delay=1", "ppc_controller/delay_compensation=1"],
                         scenario, controller, args.duration, None))
    for label, sets in deviations():
        jobs.append(((label, "revert"), "default", sets, "step", "aappc", args.duration, None))
    for i in range(len(PATH)):
        sets = [item for _, items in PATH[: i + 1] for item in items]
        jobs.append(((f"path{i}", "path"), "paper", sets, "step", "aappc", args.duration, None))
    with Pool(args.jobs) as pool, progress_bar(pool.imap(_run, jobs), total=len(jobs),
                                               desc="runs", enabled=args.progress) as bar:
        results = dict(bar)  # in the jobs' order (that of the tables and the JSON)
    figures = _figures(results, docs / "figures", args.progress)

    lines = _report(results, figures, args, docs)
    (docs / "REPRODUCTION.md").write_text("\n".join(lines) + "\n")
    summary = {f"{k[0]}_{k[1]}": r.metrics for k, r in results.items() if len(k) == 3 and k[2] == "default"}
    (docs / "reproduction_metrics.json").write_text(json.dumps(summary, indent=1) + "\n")
    print(f"wrote {docs / 'REPRODUCTION.md'} and {len(figures)} figures in {docs / 'figures'}")
    return 0


def _figures(results, out: Path, progress) -> list:
    """Figs. 3-16 (AAPPC and AAC, as the paper) and 17-18 (every law), saved under a bar."""
    drawn = []
    for scenario, title, number in CASES:
        runs = {c.upper(): results[(scenario, c, "default")].columns for c in PAPER_LAWS}
        drawn += case_figures(runs, title, number, main="AAPPC")
    for i, (scenario, title, _) in enumerate(CASES):
        runs = {c.upper(): results[(scenario, c, "default")].columns for c in LAWS}
        drawn.append(law_comparison_figure(runs, title, 17 + i))
    with progress_bar(drawn, desc="figures", unit="figure", enabled=progress) as bar:
        return [save_figure(f, out) for f in bar]


def _delay_section(results) -> list[str]:
    """M_e with the ideal zero-order hold (command_delay 0, the paper's), with one sample of
    computational delay (what a realtime loop has), and with that delay compensated by the
    controller's prediction (delay_compensation 1), same preset."""
    L = ["## Computational delay (`command_delay`) and its compensation", "",
         "The paper's loop applies the command computed from the state of sample k over the same "
         "sample (an ideal zero-order hold, `hydraulic_plant/command_delay = 0`, the default). A "
         "digital servo cannot: the command of state k acts from k + 1 on (`command_delay = 1`, "
         "what the realtime mode does; lockstep reproduces it bit for bit). With "
         "`ppc_controller/delay_compensation = 1` the controller predicts the state of k + 1 "
         "with its nominal model and the command in flight, and computes the command for "
         "t_{k+1} (ppc_controller/predictor.py; launch.sh `--mode realtime` sets both). Same "
         "default preset, no re-tuning:", "",
         "| case | controller | M_e [um], delay 0 | M_e [um] or outcome, delay 1 | "
         "M_e [um] or outcome, delay 1 compensated |",
         "|---|---|---|---|---|"]

    def outcome(run) -> str:
        return (f"{um(run.metrics['max_abs_z1'])}" if run.ok else
                "FAULT: " + run.status.replace("|", "\\|"))

    for scenario, title, _ in CASES:
        for c in LAWS:
            ideal = results[(scenario, c, "default")]
            L.append(f"| {title} | {c.upper()} | {um(ideal.metrics['max_abs_z1'])} | "
                     f"{outcome(results[(scenario, c, 'delay1')])} | "
                     f"{outcome(results[(scenario, c, 'delay1c')])} |")
    for kind, text in (("delay1", "With the delay"), ("delay1c", "With the compensation")):
        runs = {key: r for key, r in results.items() if len(key) == 3 and key[2] == kind}
        failing = sorted({key[1].upper() for key, r in runs.items() if not r.ok})
        tolerant = sorted({key[1].upper() for key in runs} - set(failing))
        L += ["", f"{text}, "
              + (", ".join(failing) + " fault in at least one case" if failing else "every law "
                 "completes both cases")
              + ("; " + ", ".join(tolerant) + " complete both cases" if tolerant and failing
                 else "") + "."]
    L.append("")
    return L


def _report(results, figures, args, docs: Path) -> list[str]:
    R = lambda s, c, p="default": results[(s, c, p)]  # noqa: E731
    L = ["# Reproduction of Shi et al. (2025), Section 4", "",
         "Regenerate everything on this page (tables, figures) with:", "",
         "    scripts/reproduce.sh", "",
         f"Set-up: the paper's plant (Table 1, Section 4 profiles), sample time 0.5 ms, RK4 plant "
         f"with the default substeps, {args.duration:g} s per run, preset `default` "
         "(config/default.yaml). Steady-state window: the last 10 s. M_e = max|z1|, mu = mean|z1|, "
         "sigma = std of |z1|, RMS of z1, all in micrometres.", "",
         "## Metrics (default preset)", "",
         "| case | controller | M_e [um] | mu [um] | sigma [um] | RMS [um] | paper's error [um] | "
         "max abs u [V] | max abs chi_1,2,3 | bounds held | z1 left +-Phi_1 |",
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for scenario, title, _ in CASES:
        for c in LAWS:
            m = R(scenario, c).metrics
            law = law_class(c)
            paper = PAPER_ERROR.get((scenario, c))
            chi = ", ".join(f"{x:.3f}" for x in m["max_abs_chi"]) or "-"
            left = ("n/a" if m["z1_left_phi1"] is None else "yes, first at t = %.4f s"
                    % m["first_phi1_exit_time"] if m["z1_left_phi1"] else "no")
            held = (m["bounds_held"] if law.ENFORCES_BOUNDS else
                    "n/a (no PPF)" if law.BOUND_RATIOS else "n/a (no bounds)")
            paper_text = ("about %.0f" % (paper * 1e6) if paper else
                          "not given (worse than AAPPC)" if c in PAPER_LAWS else "not in the paper")
            L.append(f"| {title} | {c.upper()} | {um(m['max_abs_z1'])} | {um(m['mean_abs_z1'])} | "
                     f"{um(m['std_abs_z1'])} | {um(m['rms_z1'])} | {paper_text} | "
                     f"{m['max_abs_u']:.4f} | {chi} | {held} | {left} |")
    L += ["", "## Targets", "", "| target | measured | met |", "|---|---|---|"]
    for scenario, title, _ in CASES:
        a, b = R(scenario, "aappc").metrics, R(scenario, "aac").metrics
        L.append(f"| {title}: AAPPC all abs chi_i < 1 for the whole run | max {max(a['max_abs_chi']):.3f} | "
                 f"{a['bounds_held']} |")
        L.append(f"| {title}: AAPPC steady-state max abs z1 <= {TARGET[scenario] * 1e6:.0f} um | "
                 f"{um(a['max_abs_z1'])} um | {a['max_abs_z1'] is not None and a['max_abs_z1'] <= TARGET[scenario]} |")
        if scenario == "step":
            L.append(f"| {title}: AAPPC max abs u <= 0.25 V | {a['max_abs_u']:.4f} V | {a['max_abs_u'] <= 0.25} |")
        ratio = a["max_abs_z1"] / b["max_abs_z1"] if a["max_abs_z1"] and b["max_abs_z1"] else None
        L.append(f"| {title}: AAPPC max abs z1 <= 50 % of AAC's | "
                 f"{'n/a' if ratio is None else '%.1f %%' % (100 * ratio)} | {ratio is not None and ratio <= 0.5} |")
        du = a["du_to_range_steady"]
        L.append(f"| {title}: AAPPC steady-state sample-to-sample abs du <= 1 % of u's range | "
                 f"{'n/a' if du is None else '%.3f %% (%.2e V)' % (100 * du, a['max_abs_du_steady'])} | "
                 f"{du is not None and du <= 0.01} |")
    L += ["", "AAC's z1 and the +-Phi_1 bound: the paper reports that AAC's z1 leaves +-Phi_1 in the "
          "initial transient. Measured with the default preset's Phi_1 (AAC has no PPF; its z1 is "
          "compared with the same Phi_1(t)): " + "; ".join(
              f"{title}: " + ("leaves it, first at t = %.4f s" % R(s, 'aac').metrics['first_phi1_exit_time']
                              if R(s, "aac").metrics["z1_left_phi1"] else
                              "stays inside (max abs chi_1 = %.3f)" % R(s, "aac").metrics["max_abs_chi"][0])
              for s, title, _ in CASES) + ".", ""]
    L += _delay_section(results)
    L += ["## The paper's printed parameters at 0.5 ms (preset `paper`)", "",
          "| case | controller | status |", "|---|---|---|"]
    for scenario, title, _ in CASES:
        for c in LAWS:
            r = R(scenario, c, "paper")
            note = "" if c in PAPER_LAWS else " (no printed values: the default preset)"
            L.append(f"| {title} | {c.upper()} | {r.status if not r.ok else 'ok, M_e = %s um' % um(r.metrics['max_abs_z1'])}{note} |")
    L += ["", "With the printed values the literal law (`gain_scaling = chi`) has a position gain "
          "omega_1 k_1 / Phi_1 = 1e7 1/s and cross terms coupling the loops at Phi_2/Phi_1 = 4000 rad/s, "
          "both beyond what a 2 kHz sampled loop can realise, so u saturates in the first samples and a "
          "bound is crossed within milliseconds. AAC has no bounds to cross; with the printed gains "
          "its error is large. From the printed values towards the first working point (the fewest "
          "changes that run: gains on z_i, the algebraic loop broken, no leakage adaptation, "
          "Phi_1 four times looser), one change at a time (cumulative, Case 1, AAPPC):", "",
          "| step | change | result |", "|---|---|---|"]
    for i, (label, _) in enumerate(PATH):
        r = results[(f"path{i}", "path")]
        outcome = (f"ok, M_e = {um(r.metrics['max_abs_z1'])} um, max abs u = {r.metrics['max_abs_u']:.3f} V"
                   if r.ok else f"FAULT: {r.status}")
        L.append(f"| {i + 1} | {label} | {outcome} |")
    L += ["", "## Each deviation from the printed parameters", "",
          "Default preset (Case 1, AAPPC) with one group of values put back to the printed one:", "",
          "| parameter(s) put back | values | result |", "|---|---|---|"]
    for label, sets in deviations():
        r = results[(label, "revert")]
        shown = ", ".join(s.split("/", 1)[1] for s in sets)
        outcome = (f"ok, M_e = {um(r.metrics['max_abs_z1'])} um, max abs u = {r.metrics['max_abs_u']:.3f} V"
                   if r.ok else f"FAULT: {r.status}")
        L.append(f"| {label} | `{shown}` | {outcome} |")
    L += ["", "Why each departs (see also docs/CONTROLLER.md): the gains, PPF sizes, Gamma and "
          "delta come from the tuning below; the others:", ""] + [
        f"- `{s.name}`: {s.note}" for s in AAPPC_PARAMS.specs if s.note and not s.gap]
    gaps = {s.name: s for g in NODE_GROUPS.values() for s in g.specs if s.gap}
    L += ["", "Gaps in the paper and the values chosen (both presets):", ""] + [
        f"- `{s.name}` = `{s.default!r}`{' (paper preset: `%r`)' % s.value_for('paper') if s.value_for('paper') != s.default else ''}: {s.note}"
        for s in gaps.values()]
    L += ["- The reference commands (`reference_gen`): the paper only says step-like and sine-like; "
          "the formulas are in src/reference_gen/reference_gen/signals.py."]
    tuning = docs / "records" / "tuning" / "paper_cases.json"
    L += ["", "## Tuning", ""]
    if tuning.exists():
        t = json.loads(tuning.read_text())
        ratios = {sc: R(sc, "aappc").metrics["max_abs_z1"] / R(sc, "aac").metrics["max_abs_z1"]
                  for sc, _, _ in CASES if R(sc, "aappc").ok and R(sc, "aac").ok}
        L += _robust_tuning_section(docs, t["winner"], ratios)
        L += ["", "### The first tuning (paper cases only)", ""]
        L += [f"The first default preset's gains came from `{t['command']}` (seed {t['seed']}, "
              f"{t['evaluated']} candidates, {t['wall_time_s']} s wall). Score = worst of "
              "M_e(step)/2 um, M_e(sine)/3 um, 2 M_e(AAPPC)/M_e(AAC) per case (<= 1 meets every target); "
              "infeasible = a bound violated, max abs u > 0.25 V in Case 1, or a sample-to-sample change of u "
              "larger than 1 % of its range after the first second. "
              "Id 0 is the starting point (the first working point above). Top 12:", ""] + t["table"]
        L += ["", "Its winner (the values the robust search did not change are still in "
              "`DEFAULT_TUNED`):", "", "    " + json.dumps(t["winner"])]
    else:
        L.append("docs/records/tuning/paper_cases.json is missing: run scripts/tune.sh.")
    L += _pid_section(results, docs)
    default = AAPPC_PARAMS.preset("default")
    rate5, start5 = default["adaptation_rate_5"], default["theta_hat_initial_5"]
    leak = ("theta_5 is not adapted (Gamma_55 = 0)" if rate5 == 0.0 else
            f"theta_5 is adapted (Gamma_55 = {rate5:g}, docs/CONTROLLER.md item 9) from {start5:g}")
    L += ["", "## Parameter estimates", "", "Means over the steady window [30, 40] s (AAPPC) against the "
          f"true values in the law's sign convention (theta_4 -> -f/m, theta_6 -> -D_2). {leak}; "
          "theta_6 also absorbs what it has not learnt of the leakage term, G_3 (C_t - theta_5_hat); "
          "the column 'lumped' is -D_2 + G_3 (C_t - theta_5_hat), computed from the recorded states.", "",
          "| case | theta_1 | theta_2 | theta_3 | theta_4 | theta_5 | theta_6 | true a_1, a_2, a_3, -f/m, C_t | lumped theta_6 target |",
          "|---|---|---|---|---|---|---|---|---|"]
    shares = []
    for scenario, title, _ in CASES:
        c = R(scenario, "aappc").columns
        w = c["t"] >= args.duration - 10.0
        lumped = c["true_theta6"] + _g3(c) * (c["true_theta5"] - c["theta5"])
        est = " | ".join(f"{c[f'theta{i}'][w].mean():.4g}" for i in (1, 2, 3, 4, 5, 6))
        true = ", ".join(f"{c[f'true_theta{i}'][w].mean():.4g}" for i in (1, 2, 3, 4, 5))
        L.append(f"| {title} | {est} | {true} | {lumped[w].mean():.4g} |")
        shares.append(f"{title}: theta_4 at {c['theta4'][w].mean() / c['true_theta4'][w].mean():.0%} "
                      f"of -f/m, theta_5 at {c['theta5'][w].mean() / c['true_theta5'][w].mean():.0%} "
                      f"of C_t, theta_6 at {c['theta6'][w].mean() / lumped[w].mean():.0%} of its "
                      "lumped target")
    L += ["", "; ".join(shares) + " (the law needs only a combination of the estimates that keeps the errors inside "
          "their bounds, not each parameter). The friction estimates "
          "theta_1..theta_3 do not converge to a_1..a_3: over these commands v, tanh(c_1 v) and "
          "tanh(c_2 v) - tanh(c_3 v) are nearly collinear and not persistently exciting, so the "
          "adaptation only needs their combination. The paper reports 'good convergence'; this "
          "reproduction does not see it for theta_1..theta_3 and theta_5."]
    L += ["", "## Figures", "",
          "Each figure as PNG and SVG; the zoom panels show the metrics' steady-state window "
          "on the scale of its largest peak; AAPPC is drawn over the other laws.", ""]
    L += markdown(figures, "figures/")
    return L


#: the list of the robust searches behind the default preset, in order (each continuing the
#: previous one; the last is the adopted one), kept with the records
ROBUST_CHAIN = "records/tuning/chain.json"


def _robust_tuning_section(docs, first: dict, ratios: dict) -> list[str]:
    """The robust re-tuning of the default preset over the envelope (docs/records/tuning/)."""
    names = (json.loads((docs / ROBUST_CHAIN).read_text())["default_preset"]
             if (docs / ROBUST_CHAIN).exists() else [])
    chain = [json.loads((docs / "records" / "tuning" / name).read_text()) for name in names
             if (docs / "records" / "tuning" / name).exists()]
    if not chain:
        return ["docs/records/tuning/adopted.json is missing: run scripts/tune.sh --spec "
                "config/studies/tune_default.yaml."]
    t = chain[-1]
    w = adopted(t)
    lines = [f"The default preset's gains and prescribed bounds come from {len(chain)} robust "
             "searches over the envelope of docs/ROBUSTNESS.md, on the batch engine, each "
             "starting from the previous one's winner (docs/records/README.md lists them with "
             f"their commands and notes); the last, docs/records/tuning/adopted.json, ran "
             f"`{t['command']}` ({t['evaluated']} candidates, {t['wall_time_s']} s wall). "
             "Each candidate runs every AAPPC run of the tuning spec (another seed than "
             "config/studies/envelope.yaml) and the two paper cases; it must hold every bound "
             "with no clamped sample in every run and keep the paper cases at M_e <= 2 um (step) "
             "and 3 um (sine) with max abs u <= 0.25 V; among those the smallest worst M_e / "
             "target (5 um steps, 8 um sines) wins, over the runs in the lockstep timing (runs of "
             "a spec in the realtime timing must succeed, their own worst breaks ties; "
             "axis_offline.robust_tune)."]
    which = "Winner" if "adopted_id" not in t else f"Adopted (candidate {t['adopted_id']})"
    lines += ["", f"{which}: every bound held in {w['succeeded']} of {w['runs']} tuning runs, "
              f"worst M_e / target {w['worst']:.2f}, paper cases {w['paper_um']['step']:.3f} um "
              f"and {w['paper_um']['sine']:.3f} um. Its bounds against the first tuning's: Phi_1 "
              f"final {w['point']['phi1_final'] * 1e6:.0f} um against "
              f"{first['phi1_final'] * 1e6:.0f} um, Phi_3 final {w['point']['phi3_final']:.0f} "
              f"against {first['phi3_final']:.0f} m/s^2. M_e(AAPPC)/M_e(AAC) in the targets table "
              "above: " + ", ".join(f"{100 * r:.1f} % ({sc})" for sc, r in ratios.items())
              + " (AAC shares the preset).",
              "", "    " + json.dumps(w["point"])]
    return lines


def _pid_section(results, docs: Path) -> list[str]:
    """The PID baseline: its tuning (docs/records/tuning/pid.json) and where it stands."""
    if "pid" not in LAWS:
        return []
    L = ["", "## PID baseline", "",
         "Not in the paper: the industrial position controller (PID on y with the model "
         "feed-forward of r' and r'' through the nominal valve and cylinder, back-calculation "
         "anti-windup; docs/CONTROLLER.md, PID). It needs no adaptation and no bounds, so it shows "
         "what the adaptive laws buy on this axis."]
    rows = []
    for scenario, title, _ in CASES:
        pid = results[(scenario, "pid", "default")].metrics["max_abs_z1"]
        others = ", ".join(f"{c.upper()} {um(results[(scenario, c, 'default')].metrics['max_abs_z1'])} um"
                           for c in LAWS if c != "pid")
        rows.append(f"| {title} | {um(pid)} | {others} |")
    L += ["", "| case | PID M_e [um] | the other laws |", "|---|---|---|"] + rows
    tuning = docs / "records" / "tuning" / "pid.json"
    if tuning.exists():
        t = json.loads(tuning.read_text())
        L += ["", f"Its preset comes from `{t['command']}` (seed {t['seed']}, {t['evaluated']} "
              f"candidates, {t['wall_time_s']} s wall): a seeded search over a class of set-ups, "
              "not only the paper's two (Cases 1 and 2, a faster larger step, a faster sine, and "
              "each case on a different plant: mass, bulk modulus, friction, load, flow gain; the "
              "controller keeps its nominal model). Score = the worst of M_e/2 um (step runs) and "
              "M_e/3 um (sine runs); infeasible = a run not ok, max abs u > 0.25 V in Case 1, or "
              "chatter (a sample-to-sample change of u above 1 % of its range after the first "
              "second). Top 12:", ""] + t["table"]
        L += ["", "Winner (now `PID_TUNED` in src/ppc_controller/ppc_controller/pid.py):", "",
              "    " + json.dumps(t["winner"])]
    else:
        L.append("docs/records/tuning/pid.json is missing: run scripts/tune.sh --controller pid.")
    return L


if __name__ == "__main__":
    sys.exit(main())
