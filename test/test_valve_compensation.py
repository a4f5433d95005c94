"""The controller's valve-lag term: off it sends the law's command bit for bit; on, a spool of
the second order it inverts follows the law's command far closer than without it.

The spool is integrated here independently (the continuous model in 100 fine RK4 steps per
sample, the command held over each sample), not with the plant's kernel.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from axis_common.paramspec import ParamError
from axis_runtime.config import resolve
from ppc_controller.registry import core_group
from ppc_controller.valve_compensation import ValveCompensation, compensate, pack

pytestmark = pytest.mark.unit

T = 5e-4


def _values(**changes):
    values = {n: v for n, v in resolve().controller.items()
              if n in core_group("aappc").names()}
    return {**values, **changes}


def _spool(sent, f_n: float, zeta: float) -> np.ndarray:
    """The spool position at every sample instant for the commands ``sent`` held over each
    sample: x'' = w^2 (u - x) - 2 zeta w x'."""
    w = 2.0 * math.pi * f_n
    n, h = 100, T / 100
    x = xd = 0.0
    out = np.empty(len(sent))
    for k, u in enumerate(sent):
        out[k] = x
        for _ in range(n):
            def rate(p, q):
                return q, w * w * (u - p) - 2 * zeta * w * q
            a1, b1 = rate(x, xd)
            a2, b2 = rate(x + 0.5 * h * a1, xd + 0.5 * h * b1)
            a3, b3 = rate(x + 0.5 * h * a2, xd + 0.5 * h * b2)
            a4, b4 = rate(x + h * a3, xd + h * b3)
            x += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
            xd += h / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
    return out


def test_off_sends_the_command_as_it_is():
    cv = pack(_values())
    commands = np.random.default_rng(5).normal(size=50)
    assert [compensate(cv, u) for u in commands] == list(commands)
    assert not ValveCompensation(_values()).on


@pytest.mark.parametrize("f_n, zeta", [(60.0, 0.5), (100.0, 0.7), (300.0, 0.9)])
def test_a_spool_it_inverts_follows_the_command(f_n, zeta):
    t = np.arange(400) * T
    u = 2.0 * np.sin(2 * math.pi * 5.0 * t) * (1 - np.exp(-t / 0.02))  # V, smooth from rest
    comp = ValveCompensation(_values(**{"valve_compensation.natural_frequency": f_n,
                                        "valve_compensation.damping": zeta}))
    sent = [comp(x) for x in u]
    plain = np.abs(_spool(u, f_n, zeta) - u)[100:].max()
    inverted = np.abs(_spool(sent, f_n, zeta) - u)[100:].max()
    # what is left is the hold's: half a sample of the command's slope, 2 V * 10 pi * T / 2
    hold = 2.0 * 10 * math.pi * T / 2
    assert inverted < 1.02 * hold < 0.25 * plain, (inverted, hold, plain)


def test_the_command_sent_stays_inside_the_valve_command_limit():
    comp = ValveCompensation(_values(**{"valve_compensation.natural_frequency": 60.0}))
    limit = _values()["valve_command_limit"]
    sent = [comp(u) for u in (0.0, 9.0, -9.0, 9.0)]
    assert max(abs(s) for s in sent) == limit


def test_a_live_limit_change_keeps_the_last_commands():
    values = _values(**{"valve_compensation.natural_frequency": 100.0})
    a, b = ValveCompensation(values), ValveCompensation(values)
    for u in (0.1, 0.3, 0.2):
        a(u), b(u)
    b.update({**values, "valve_command_limit": 5.0})
    assert a(0.25) == b(0.25)


def test_a_damping_at_or_below_zero_is_refused():
    with pytest.raises(ParamError, match="valve_compensation.damping"):
        core_group("aappc").validate(_values(**{"valve_compensation.damping": 0.0}))


def test_the_term_needs_one_sample_of_prediction_besides_the_command_delay():
    term = "ppc_controller/valve_compensation.natural_frequency=150.0"
    with pytest.raises(ParamError) as info:
        resolve(sets=[term])
    assert "needs 'delay_compensation' = 1, or 2 with hydraulic_plant/command_delay = 1" in \
        str(info.value)
    for delay, compensation in ((1, 1), (0, 2)):
        with pytest.raises(ParamError) as info:
            resolve(sets=[term, f"ppc_controller/delay_compensation={compensation}",
                          f"hydraulic_plant/command_delay={delay}"])
        assert (f"command_delay = {delay} needs ppc_controller/delay_compensation = "
                f"{1 + delay}") in str(info.value), info.value
    for delay in (0, 1):  # the term's sample, and the realtime timing's besides
        config = resolve(sets=[term, f"ppc_controller/delay_compensation={1 + delay}",
                               f"hydraulic_plant/command_delay={delay}"])
        assert config.controller["valve_compensation.natural_frequency"] == 150.0
    # two samples are the most the prediction covers
    with pytest.raises(ParamError, match=r"'measurement_delay' = 3: the prediction covers at "
                                         r"most 2 samples"):
        resolve(sets=["ppc_controller/delay_compensation=2", "ppc_controller/measurement_delay=1"])
