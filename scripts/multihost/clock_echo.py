"""The sim time of a running run as any observer sees it: ``maglev topic echo /clock``."""

from __future__ import annotations

from collections.abc import Iterable, Iterator


def echo_command(maglev: str) -> list[str]:
    """``maglev topic echo /clock`` printing the stamp only; it waits up to 120 s for the topic
    (a busy machine brings a run up slower than the 5 s default).
    """
    return [maglev, "topic", "echo", "/clock", "--field", "clock", "--timeout", "120"]


def sim_times(lines: Iterable[str]) -> Iterator[float]:
    """Sim time [s] of every message in the ``sec: N`` / ``nanosec: M`` lines of the echo."""
    sec = None
    for line in lines:
        if line.startswith("sec:"):
            sec = int(line.split()[1])
        elif line.startswith("nanosec:") and sec is not None:
            yield sec + int(line.split()[1]) * 1e-9
