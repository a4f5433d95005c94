"""``scripts/export_fmu.sh``: the plant as an FMI 2.0 co-simulation FMU, built with pythonfmu.

Main entries: :func:`export_fmu`, :func:`main`. The FMU holds :mod:`axis_offline.fmu_slave`,
the packages it imports (``axis_common``, ``hydraulic_plant``, without their caches) and the
parameter values it was exported with (the preset, then ``--params``, then ``--set``: validated
here, as for a run). What it needs on the importing machine: docs/FMU.md.
"""
from __future__ import annotations

import argparse
import importlib
import json
import shutil
import sys
import tempfile
from pathlib import Path

from axis_common.paramspec import ParamError
from axis_runtime.cli import Parser, fail, run_cli
from axis_runtime.config import PRESETS, resolve

PROG = "export_fmu.sh"
#: the project's packages the FMU carries: those the slave imports, and nothing else
CARRIED = ("axis_common", "hydraulic_plant")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog=PROG, description="Build an FMI 2.0 co-simulation FMU of the hydraulic "
                    "plant (inputs u, F_L; outputs y, v, P1, P2; its parameters as FMU "
                    "parameters, starting at the values given here).")
    parser.add_argument("--out", required=True, metavar="FILE.fmu", help="the FMU to write")
    parser.add_argument("--preset", choices=PRESETS, default="default",
                        help="parameter preset (default: default)")
    parser.add_argument("--params", metavar="FILE.yaml", default=None,
                        help="ROS 2 parameter file applied on top of the preset (its "
                        "hydraulic_plant entries become the FMU's parameter values)")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                        help="override one plant parameter ([hydraulic_plant/]NAME=VALUE); "
                        "repeatable")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing FILE.fmu")
    return parser


def plant_values(preset: str = "default", params_file: str | None = None,
                 sets=()) -> dict[str, object]:
    """The plant core's validated values of a run configured so (raises ParamError)."""
    from hydraulic_plant.parameters import PLANT_CORE

    plant = resolve(preset, params_file, sets).plant
    return {spec.name: plant[spec.name] for spec in PLANT_CORE.specs}


def check_out(out: str, overwrite: bool) -> str | None:
    """The problem with ``--out`` as one line, or None."""
    path = Path(out)
    if path.suffix != ".fmu":
        return f"--out {out}: an FMU's name ends in .fmu"
    if path.is_dir():
        return f"--out {out}: is a directory"
    if path.exists() and not overwrite:
        return f"--out {out}: exists; choose another name or pass --overwrite"
    if not path.parent.resolve().is_dir():
        return f"--out {out}: no directory {path.parent}"
    return None


def export_fmu(out: str | Path, values: dict[str, object]) -> Path:
    """Write the FMU of the plant with ``values`` (a validated plant core set) to ``out``."""
    from pythonfmu import FmuBuilder

    from . import fmu_slave

    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="axis-fmu-") as tmp:
        stage = Path(tmp) / "stage"
        stage.mkdir()
        script = stage / Path(fmu_slave.__file__).name
        shutil.copy2(fmu_slave.__file__, script)
        (stage / fmu_slave.VALUES_FILE).write_text(json.dumps(values, indent=1) + "\n")
        for package in CARRIED:
            source = Path(importlib.import_module(package).__file__).resolve().parent
            shutil.copytree(source, stage / package,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        carried = [stage / fmu_slave.VALUES_FILE] + [stage / package for package in CARRIED]
        built = FmuBuilder.build_FMU(script, dest=Path(tmp) / "fmu", project_files=carried)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(built), out)
    return out


def _body(args) -> int:
    problem = check_out(args.out, args.overwrite)
    if problem:
        return fail(PROG, problem)
    try:
        values = plant_values(args.preset, args.params, args.sets)
    except ParamError as exc:
        return fail(PROG, str(exc))
    path = export_fmu(args.out, values)
    print(path)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_cli(PROG, _body, args)


if __name__ == "__main__":
    sys.exit(main())
