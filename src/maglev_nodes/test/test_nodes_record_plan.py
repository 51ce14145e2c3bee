"""What a run records (``--record-topics``, ``--record-every``): the plan's choices and refusals
(the recordings themselves: tests/runtime/test_runtime_run_options.py).
"""

import pytest

from maglev_cosim.bringup import build_models
from maglev_cosim.scenario import Scenario
from maglev_interfaces import topics as T
from maglev_nodes.record_plan import SUMMARY_TOPICS, record_plan

SC = Scenario(speed_kmh=300.0, duration_s=0.05, mode="single")


@pytest.fixture(scope="module")
def shape():
    return build_models(SC).shape


def test_plan_choices_and_refusals(shape):
    assert not record_plan(None, None, shape).limited
    p = record_plan("/control/*, /vehicle/magnet_current", 5, shape)
    assert p.topics == (
        T.T_CURRENT,
        "/control/group0/voltage",
        "/control/group1/voltage",
        "/control/group2/voltage",
    )
    recorded = [t for t, _ in p.step_topics(shape)]
    assert set(SUMMARY_TOPICS) <= set(recorded) and len(recorded) == 8
    assert p.metadata(shape)["every"] == 5 and p.args() == [
        "--record-topics",
        ",".join(p.topics),
        "--record-every",
        "5",
    ]
    with pytest.raises(ValueError, match=r"--record-topics: '/vehicle/pole_forces' matches no"):
        record_plan("/vehicle/pole_forces", None, shape)  # a fine-model topic, coarse run
    with pytest.raises(
        ValueError, match=r"--record-every 0: allowed an integer in \[1, 1000000\]"
    ):
        record_plan(None, 0, shape)
    with pytest.raises(ValueError, match="--record-topics '': give topic names"):
        record_plan(" , ", None, shape)
