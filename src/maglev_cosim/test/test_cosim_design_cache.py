"""Designed MPC groups are cached by their inputs (``maglev_control.design``): every design is a
fresh group that behaves bit for bit as one designed from scratch, whatever was done with the
groups handed out before.
"""

import numpy as np

from maglev_control import design
from maglev_cosim.bringup import build_models, design_controller
from maglev_cosim.scenario import Scenario


def _samples(mpc, k: int) -> np.ndarray:
    """The voltages of ``k`` samples on a fixed, non-trivial measurement sequence."""
    n, out = mpc.n, []
    for j in range(k):
        s = mpc.model.s0 + 2e-4 * np.sin(0.3 * j + np.arange(n))
        queued = np.tile(mpc.model.u0 + 0.1 * j, (mpc.delay, 1))
        out.append(mpc.step(s, np.zeros(n), mpc.model.i0 + 0.5, queued))
    return np.array(out)


def test_a_cached_design_is_a_fresh_group_equal_to_one_designed_from_scratch():
    m = build_models(Scenario(speed_kmh=600.0, duration_s=0.01))
    design._designed.cache_clear()
    first = design_controller(m, 1)
    v_first = _samples(first, 30)  # stepped: must not change what the cache hands out next
    again = design_controller(m, 1)
    assert again is not first and design._designed.cache_info().hits == 1
    design._designed.cache_clear()
    scratch = design_controller(m, 1)
    assert design._designed.cache_info().hits == 0
    np.testing.assert_array_equal(_samples(again, 30), v_first)
    np.testing.assert_array_equal(_samples(scratch, 30), v_first)


def test_other_inputs_give_another_design():
    m = build_models(Scenario(speed_kmh=600.0, duration_s=0.01))
    d1 = build_models(Scenario(speed_kmh=600.0, duration_s=0.01, control_delay_steps=1))
    d2 = build_models(Scenario(speed_kmh=600.0, duration_s=0.01, control_delay_steps=3))
    assert (design_controller(d1, 0).delay, design_controller(d2, 0).delay) == (1, 3)
    assert (design_controller(m, 0).n, design_controller(m, 1).n) == (17, 14)  # other magnets
