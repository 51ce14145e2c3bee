"""maglev_params.checks.check_number: ranges, open bounds, integers, None, booleans."""

import math

import pytest

from maglev_params.checks import check_number


def test_values_in_range_pass():
    check_number("f.yaml", "x", 0.5, 0.0, 1.0)
    check_number("f.yaml", "x", 1.0, 0.0, 1.0, lo_open=True)
    check_number("f.yaml", "n", 3, 1, 5, integer=True)
    check_number("f.yaml", "x", None, 0.0, 1.0, optional=True)


@pytest.mark.parametrize(
    "value, kwargs, match",
    [
        (1.5, {}, r"f.yaml: field 'x' = 1.5 is out of range \[0.0, 1.0\]"),
        (0.0, {"lo_open": True}, r"'x' = 0.0 is out of range \(0.0, 1.0\]"),
        (math.nan, {}, r"'x' = nan is out of range"),
        (2.0, {"integer": True}, r"'x' must be an integer in \[0.0, 1.0\], got 2.0"),
        (True, {}, r"'x' must be a number"),
        ("1", {}, r"'x' must be a number"),
        (None, {}, r"'x' must be a number"),
    ],
)
def test_values_out_of_range_or_of_the_wrong_type_are_refused(value, kwargs, match):
    with pytest.raises(ValueError, match=match):
        check_number("f.yaml", "x", value, 0.0, 1.0, **kwargs)
