"""One range check for the configuration fields that are not ROS 2 parameters (scenario fields,
irregularity profiles): the message names where the value came from, the field, the value and
the allowed range.
"""

from __future__ import annotations

import math
from typing import Any


def check_number(
    source: str,
    name: str,
    value: Any,
    lo: float,
    hi: float,
    lo_open: bool = False,
    integer: bool = False,
    optional: bool = False,
) -> None:
    """ValueError unless ``value`` is a number (an integer if ``integer``) in [lo, hi] ((lo, hi]
    if ``lo_open``), or None if ``optional``; booleans are not numbers.
    """
    if value is None and optional:
        return
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    rng = f"{'(' if lo_open else '['}{lo}, {hi}]"
    if isinstance(value, bool) or not ok_type:
        kind = "an integer" if integer else "a number"
        raise ValueError(f"{source}: field '{name}' must be {kind} in {rng}, got {value!r}")
    if not math.isfinite(value) or value < lo or value > hi or (lo_open and value == lo):
        raise ValueError(f"{source}: field '{name}' = {value!r} is out of range {rng}")
