"""Parameters several nodes declare with the same meaning, one declaration each.

``PHYSICAL`` is the axis's physical description (Table 1 and the friction shapes), simulated by
the plant and held as a nominal copy by a model-based controller (``NODE/NAME`` in ``--set``
gives one node another value: a model mismatch); docs/ARCHITECTURE.md, "The physics kernel".
"""
from __future__ import annotations

from .paramspec import ParamSpec

__all__ = ["AUTOSTART", "PHYSICAL", "RUN_ID", "SAMPLE_TIME", "WAIT_FOR_SUBSCRIBER"]

SAMPLE_TIME = ParamSpec(
    "sample_time", 5e-4, "s", "Controller sample time; the plant holds u over one sample",
    min=1e-5, max=1e-2, read_only=True)

WAIT_FOR_SUBSCRIBER = ParamSpec(
    "wait_for_subscriber", "", "",
    "Start-up: publish nothing until the node of this name in this node's namespace subscribes "
    "to this node's topics, so that it records from sample 0 (the plant fails after "
    "peer_timeout, the others warn after 10 s); empty = do not wait. launch.sh sets the "
    "recorder's name unless --no-record", read_only=True)

#: see axis_common.run_identity
RUN_ID = ParamSpec(
    "run_id", "", "",
    "Identity of the graph run this node belongs to, carried by every array message "
    "(layout.dim[0] label samples@RUN_ID); a message of another run stops the node with a "
    "fault naming its publishers. Empty: the plant makes one up, the other nodes adopt the "
    "plant's. launch.sh gives every node of a run the same fresh id",
    pattern=r"[A-Za-z0-9_-]{0,32}", pattern_hint="up to 32 letters, digits, '_' or '-'",
    read_only=True)

#: the managed nodes (plant, controller): axis_common.lifecycle
AUTOSTART = ParamSpec(
    "lifecycle.autostart", True, "",
    "Managed node: true = configure and activate itself at start (a plain node's behaviour); "
    "false = start unconfigured and wait for the lifecycle transitions (scripts/lifecycle.sh, "
    "ros2 lifecycle set; launch.sh --managed brings the graph up in order)", read_only=True)

# Table 1 -----------------------------------------------------------------------------------
PHYSICAL = (
    ParamSpec("load_mass", 30.0, "kg", "Load mass m_l (Table 1)", min=0.0, min_exclusive=True,
              max=1e5),
    ParamSpec("piston_area", 904.778e-6, "m^2", "Effective piston area A (Table 1)", min=0.0,
              min_exclusive=True, max=1.0),
    ParamSpec("supply_pressure", 10e6, "Pa", "Supply pressure P_s (Table 1)", min=0.0,
              min_exclusive=True, max=1e9),
    ParamSpec("return_pressure", 0.1e6, "Pa", "Return pressure P_r (Table 1)", min=0.0, max=1e9),
    ParamSpec("chamber1_volume", 3.98e-5, "m^3",
              "Chamber 1 volume V_01 at y = 0 (Table 1); V_1 = V_01 + A y",
              min=0.0, min_exclusive=True, max=1.0),
    ParamSpec("chamber2_volume", 3.98e-5, "m^3",
              "Chamber 2 volume V_02 at y = 0 (Table 1); V_2 = V_02 - A y",
              min=0.0, min_exclusive=True, max=1.0),
    ParamSpec("bulk_modulus", 700e6, "Pa", "Effective oil bulk modulus beta_e (Table 1)",
              min=0.0, min_exclusive=True, max=1e11),
    ParamSpec("flow_gain", 7.937e-8, "m^4/(s V sqrt(N))", "Valve flow gain k_q (Table 1)",
              min=0.0, min_exclusive=True, max=1.0),
    ParamSpec("friction_shape_c1", 1000.0, "s/m",
              "Coulomb friction shape c_1 in tanh(c_1 v) (not given in the paper)",
              min=0.0, max=1e7, note="gap in the paper; the shape is chosen in docs/MODEL.md", gap=True),
    ParamSpec("friction_shape_c2", 1000.0, "s/m",
              "Stribeck shape c_2 in tanh(c_2 v) - tanh(c_3 v) (not given in the paper)",
              min=0.0, max=1e7, note="gap in the paper; the shape is chosen in docs/MODEL.md", gap=True),
    ParamSpec("friction_shape_c3", 100.0, "s/m",
              "Stribeck shape c_3 in tanh(c_2 v) - tanh(c_3 v) (not given in the paper)",
              min=0.0, max=1e7, note="gap in the paper; the shape is chosen in docs/MODEL.md", gap=True),
)
