"""What a run records: which per-step topics, and at which steps (``maglev run --record-topics``,
``--record-every``).

The default records every data topic at every step.  For long runs a plan may name a subset of
the topics (names or shell-style patterns) and record them only every N-th step; the topics the
run's summary is computed from (:data:`SUMMARY_TOPICS`) are always recorded, at every step, so a
limited bag still gives the same ``summary.json``.  The bag's ``maglev_run`` metadata says what
was recorded (:meth:`RecordPlan.metadata`; ``RunData.recording`` reads it back).
"""

from __future__ import annotations

import fnmatch
from dataclasses import dataclass

from maglev_cosim.bringup import RunShape
from maglev_interfaces import topics as T

#: what ``summary.json`` is computed from (maglev_app.results.summary_from_mcap)
SUMMARY_TOPICS = (T.T_GAP_GMU, T.T_MOTION_GMU, T.T_MIDSPAN, T.T_STATE)
MAX_EVERY = 1_000_000


@dataclass(frozen=True)
class RecordPlan:
    """Which per-step topics are recorded (None: all) and every how many steps (the others
    than :data:`SUMMARY_TOPICS`).
    """

    topics: tuple[str, ...] | None = None
    every: int = 1

    @property
    def limited(self) -> bool:
        return self.topics is not None or self.every != 1

    def step_topics(self, shape: RunShape) -> list[tuple[str, str]]:
        """The recorded per-step topics (name, type), in the contract's order."""
        table = [(s.name, s.msg_type) for s in T.run_topics(shape.n_groups, shape.magnet_model)]
        if self.topics is None:
            return table
        keep = set(self.topics) | set(SUMMARY_TOPICS)
        return [t for t in table if t[0] in keep]

    def metadata(self, shape: RunShape) -> dict | None:
        """The bag's record of the plan (None for the default: everything, every step)."""
        if not self.limited:
            return None
        return {
            "topics": [t for t, _ in self.step_topics(shape)],
            "every": self.every,
            "every_step": list(SUMMARY_TOPICS),
        }

    def args(self) -> list[str]:
        """The sim clock's options for this plan."""
        out = [] if self.topics is None else ["--record-topics", ",".join(self.topics)]
        return out + ([] if self.every == 1 else ["--record-every", str(self.every)])


#: the default: every topic at every step
RECORD_ALL = RecordPlan()


def record_plan(topics: str | None, every: int | None, shape: RunShape) -> RecordPlan:
    """The plan of ``--record-topics PATTERNS`` (comma separated names or shell patterns, None:
    all) and ``--record-every N`` (None: 1).

    Raises ValueError naming the option, the value and what is allowed.
    """
    names = [s.name for s in T.run_topics(shape.n_groups, shape.magnet_model)]
    chosen: tuple[str, ...] | None = None
    if topics is not None:
        pats = [p.strip() for p in topics.split(",") if p.strip()]
        if not pats:
            raise ValueError("--record-topics '': give topic names or patterns, e.g. '/vehicle/*'")
        picked: list[str] = []
        for p in pats:
            hit = [n for n in names if fnmatch.fnmatchcase(n, p)]
            if not hit:
                raise ValueError(
                    f"--record-topics: {p!r} matches no topic of this run; allowed: {names}"
                )
            picked += [n for n in hit if n not in picked]
        chosen = tuple(n for n in names if n in picked)
    if every is None:
        every = 1
    if isinstance(every, bool) or not isinstance(every, int) or not 1 <= every <= MAX_EVERY:
        raise ValueError(f"--record-every {every!r}: allowed an integer in [1, {MAX_EVERY}]")
    return RecordPlan(chosen, every)
