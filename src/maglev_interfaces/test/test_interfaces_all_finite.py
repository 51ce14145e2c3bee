"""all_finite: exact, also where the fast sum overflows."""

import numpy as np
import pytest

from maglev_interfaces.codec import JointStateCodec
from maglev_interfaces.lockstep import ContractViolation, all_finite, check_finite


# the overflowing sums warn (numpy's RuntimeWarning); that is the case under test
@pytest.mark.filterwarnings(
    "ignore:overflow encountered:RuntimeWarning", "ignore:invalid value encountered:RuntimeWarning"
)
def test_all_finite_exact():
    assert all_finite(np.array([1.0, -2.0]), np.zeros(0), np.zeros(3))
    assert all_finite(np.array([1e308, 1e308, -1e308]))  # the sum overflows, the data do not
    assert not all_finite(np.array([1.0, np.nan]))
    assert not all_finite(np.zeros(2), np.array([np.inf, -np.inf]))  # the sum is nan
    assert not all_finite(np.array([1e308, 1e308, np.inf]))


def test_check_finite_is_one_validator_per_topic_that_checks_a_message_once():
    """Shared by a process's subscribers of a topic; a decoded message (immutable) passed once
    is not checked again; every new message is, and a non-finite one is named.
    """
    v = check_finite("/t", ("position",))
    assert check_finite("/t", ("position",)) is v
    c = JointStateCodec(["a", "b"], ("position",))
    good = c.decode(c.encode(0, np.array([1.0, 2.0])))
    v(good, 0)
    v(good, 0)
    bad = c.decode(c.encode(1, np.array([1.0, np.nan])))
    with pytest.raises(ContractViolation, match=r"'position'\[1\] = nan"):
        v(bad, 1)
    with pytest.raises(ContractViolation):  # a failed message is never remembered as passed
        v(bad, 1)


# the overflowing sums warn (numpy's RuntimeWarning); that is a case under test
@pytest.mark.filterwarnings(
    "ignore:overflow encountered:RuntimeWarning", "ignore:invalid value encountered:RuntimeWarning"
)
def test_check_finite_trusts_only_a_true_verdict_and_names_the_element_otherwise():
    """A message whose codec could not prove it finite (a sum that overflows; padding of another
    sender) is checked field by field: it passes if its fields are finite and is rejected naming
    the element if not.
    """
    v = check_finite("/u", ("position", "velocity"))
    c = JointStateCodec(["a", "b"], ("position", "velocity"))
    big = c.decode(c.encode(0, np.array([1e308, 1e308]), np.array([1e308, 1.0])))
    assert big.finite is False
    v(big, 0)  # finite numbers: passes
    bad = c.decode(c.encode(1, np.array([1.0, 2.0]), np.array([np.inf, 1.0])))
    with pytest.raises(ContractViolation, match=r"'velocity'\[0\] = inf"):
        v(bad, 1)
