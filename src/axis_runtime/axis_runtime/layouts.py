"""Foxglove and PlotJuggler layouts with the paper's plots, by signal name, from the contracts.

Main entries: :func:`series` (every plotted path, for the test against a recording) and the
layout builders that ``scripts/dev/gen_config.py`` writes to ``config/foxglove_layout.json`` and
``config/plotjuggler_layout.xml``. What they show: docs/NODES.md, "Viewing a run".
"""
from __future__ import annotations

import json
import re
import sys
from typing import NamedTuple, Optional
from xml.sax.saxutils import quoteattr

from axis_common.contract import DEFAULT_NAMESPACE, REFERENCE, STATE, ArrayContract
from ppc_controller.registry import diagnostics_contract
from .cli import Parser

__all__ = ["Series", "series", "plots", "foxglove_layout", "foxglove_layout_text",
           "axis_3d_panel",
           "plotjuggler_layout", "check_layout", "main"]


class Series(NamedTuple):
    plot: str  # the plot's title
    topic: str  # fully qualified
    index: int  # index into the row's data
    name: str  # the contract's field name
    unit: str
    negate: bool = False  # drawn as -value (the lower bound -Phi_i)

    @property
    def label(self) -> str:
        return f"{'-' if self.negate else ''}{self.name} [{self.unit}]"


def _of(plot: str, contract: ArrayContract, name: str, namespace: str,
        negate: bool = False) -> Series:
    i = contract.index(name)
    return Series(plot, contract.topic(namespace), i, name, contract.units[i], negate)


def plots(controller_type: str = "aappc", namespace: str = DEFAULT_NAMESPACE
          ) -> dict[str, list[Series]]:
    """Plot title -> its series, for the law ``controller_type``."""
    diag = diagnostics_contract(controller_type)
    fields = set(diag.fields)
    out = {"tracking: r and y": [_of("tracking: r and y", REFERENCE, "r", namespace),
                                 _of("tracking: r and y", STATE, "y", namespace)]}
    for i in (1, 2, 3):
        if f"z{i}" not in fields:
            continue
        title = f"z{i}" + (f" with +-Phi{i}" if f"Phi{i}" in fields else "")
        out[title] = [_of(title, diag, f"z{i}", namespace)]
        if f"Phi{i}" in fields:
            out[title] += [_of(title, diag, f"Phi{i}", namespace),
                           _of(title, diag, f"Phi{i}", namespace, negate=True)]
    out["control input u"] = [_of("control input u", diag, "u", namespace)]
    thetas = [f"theta{i}" for i in range(1, 7) if f"theta{i}" in fields]
    if thetas:
        out["estimates theta1..6"] = [_of("estimates theta1..6", diag, n, namespace)
                                      for n in thetas]
    out["pressures P1, P2"] = [_of("pressures P1, P2", STATE, n, namespace)
                               for n in ("P1", "P2")]
    return out


def series(controller_type: str = "aappc", namespace: str = DEFAULT_NAMESPACE) -> list[Series]:
    return [s for group in plots(controller_type, namespace).values() for s in group]


def _foxglove_path(s: Series) -> str:
    return f"{s.topic}.data[{s.index}]" + ("@negative" if s.negate else "")


def foxglove_layout(controller_type: str = "aappc", namespace: str = DEFAULT_NAMESPACE) -> dict:
    """A Foxglove layout (Layouts > Import): one Plot panel per plot, stacked in two columns;
    x axis = the message log time, which the recorder sets to the sample time; beside them
    the 3D panel of the axis (:func:`axis_3d_panel`)."""
    config, ids = {}, []
    for n, (title, group) in enumerate(plots(controller_type, namespace).items()):
        panel = f"Plot!axis{n}"
        ids.append(panel)
        config[panel] = {
            "title": title,
            "paths": [{"value": _foxglove_path(s), "enabled": True, "label": s.label,
                       "timestampMethod": "receiveTime"} for s in group],
            "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
            "legendDisplay": "top", "isSynced": True, "xAxisVal": "timestamp",
        }

    def stack(panels: list[str]):
        if len(panels) == 1:
            return panels[0]
        half = len(panels) // 2
        return {"direction": "column", "first": stack(panels[:half]),
                "second": stack(panels[half:]), "splitPercentage": 100 * half / len(panels)}

    half = (len(ids) + 1) // 2
    config[_PANEL_3D] = axis_3d_panel()
    plots_grid = {"direction": "row", "first": stack(ids[:half]),
                  "second": stack(ids[half:]), "splitPercentage": 50}
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0},
            "layout": {"direction": "row", "first": plots_grid, "second": _PANEL_3D,
                       "splitPercentage": 75}}


_PANEL_3D = "3D!axis"


def axis_3d_panel() -> dict:
    """Foxglove's 3D panel for the axis: the URDF from ``/robot_description`` (a layer of
    the panel), its rod moved by ``/tf`` (both written by the recorder:
    :mod:`axis_runtime.recorder_tf`), the view following the cylinder."""
    from .recorder_tf import DESCRIPTION_TOPIC
    from .urdf import BASE_LINK

    return {
        "followTf": BASE_LINK, "followMode": "follow-pose",
        "cameraState": {"distance": 0.5, "perspective": True, "phi": 60.0, "thetaOffset": 45.0,
                        "target": [0, 0, 0], "targetOffset": [0.05, 0, 0],
                        "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01,
                        "far": 100},
        "scene": {}, "transforms": {}, "topics": {},
        "layers": {"axis": {"layerId": "foxglove.Urdf", "instanceId": "axis",
                            "label": "axis (URDF)", "visible": True, "sourceType": "topic",
                            "topic": DESCRIPTION_TOPIC, "framePrefix": "",
                            "displayMode": "visual"}},
    }


def foxglove_layout_text(controller_type: str = "aappc") -> str:
    return json.dumps(foxglove_layout(controller_type), indent=2) + "\n"


_COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b")


def plotjuggler_layout(controller_type: str = "aappc", namespace: str = DEFAULT_NAMESPACE
                       ) -> str:
    """A PlotJuggler layout (File > Load layout) with the same plots; curves are named as
    PlotJuggler's ROS 2 parser names array elements (``/topic/data[i]``). The lower bounds
    -Phi_i are left out: PlotJuggler layouts cannot negate a curve without a custom function."""
    groups = list(plots(controller_type, namespace).items())
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<root>",
             ' <tabbed_widget parent="main_window" name="Main Window">',
             ' <Tab tab_name="paper plots" containers="1">', "  <Container>",
             f'   <DockSplitter orientation="-" count="{len(groups)}" '
             f'sizes="{";".join(["%.4f" % (1 / len(groups))] * len(groups))}">']
    for title, group in groups:
        lines += [f"    <DockArea name={quoteattr(title)}>",
                  '     <plot mode="TimeSeries" style="Lines" flip_x="false" flip_y="false">']
        for i, s in enumerate(x for x in group if not x.negate):
            lines.append(f'      <curve name={quoteattr(f"{s.topic}/data[{s.index}]")} '
                         f'color="{_COLORS[i % len(_COLORS)]}"/>')
        lines += ["     </plot>", "    </DockArea>"]
    lines += ["   </DockSplitter>", "  </Container>", " </Tab>",
              ' <currentTabIndex index="0"/>', " </tabbed_widget>",
              ' <use_relative_time_offset enabled="0"/>', "</root>"]
    return "\n".join(lines) + "\n"


_PATH = re.compile(r"^(?P<topic>/[^.]+)\.data\[(?P<index>\d+)\](?:@\w+)?$")


def check_layout(layout: dict, recording) -> list[str]:
    """Problems (one line each) of a Foxglove layout's plot paths against a recording: a topic
    the recording lacks, a path that is not ``/topic.data[i]``, an index past a row, or a
    series label that is not the field the contract puts at that index. [] = all resolve."""
    from .mcap_reader import iter_messages
    from axis_common.codec import parse_array

    wanted = {}
    for panel, config in layout.get("configById", {}).items():
        for path in config.get("paths", []):
            wanted.setdefault(path.get("value", ""), []).append((panel, path.get("label", "")))
    problems, fields = [], {}
    for topic in {m.group("topic") for v in wanted if (m := _PATH.match(v))}:
        for message in iter_messages(recording, [topic]):
            dims = parse_array(message.data).dims
            if len(dims) != 2 or dims[0][1] != 1:
                problems.append(f"{topic}: messages of {dims[0][1] if dims else '?'} rows, not "
                                f"one sample each")
            fields[topic] = dims[1][0].split(",") if len(dims) == 2 else []
            break
    for value, uses in sorted(wanted.items()):
        m = _PATH.match(value)
        if m is None:
            problems.append(f"{value}: not a /topic.data[i] path")
            continue
        topic, index = m.group("topic"), int(m.group("index"))
        if topic not in fields:
            problems.append(f"{value}: the recording has no messages on {topic}")
        elif index >= len(fields[topic]):
            problems.append(f"{value}: index {index} past the {len(fields[topic])} fields")
        else:
            for panel, label in uses:
                name = label.split(" [", 1)[0].lstrip("-")
                if name and name != fields[topic][index]:
                    problems.append(f"{value} ({panel}): labelled {name!r}, the recording's "
                                    f"field {index} is {fields[topic][index]!r}")
    return problems


def main(argv: Optional[list[str]] = None) -> int:
    """``python -m axis_runtime.layouts LAYOUT.json BAG|FILE.mcap``: check a Foxglove layout's
    paths against a recording (exit 0: all resolve; 2: the problems, one per line)."""
    import argparse

    from .cli import fail
    from .mcap_reader import RecordingError

    ap = Parser(prog="python -m axis_runtime.layouts",
                                 description=main.__doc__.split("\n")[0])
    ap.add_argument("layout", metavar="LAYOUT.json")
    ap.add_argument("recording", metavar="BAG|FILE.mcap")
    args = ap.parse_args(argv)
    try:
        with open(args.layout) as f:
            layout = json.load(f)
        problems = check_layout(layout, args.recording)
    except (OSError, ValueError, RecordingError) as exc:
        return fail("layouts", f"{exc}")
    for line in problems:
        print(f"layouts: {line}", file=sys.stderr)
    if problems:
        return 2
    print(f"layouts: every path of {args.layout} resolves in {args.recording}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
