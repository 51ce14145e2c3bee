"""Speed x stiffness sweep: run matrix, parallel runs, resumable, every outcome kept.

Each run is ``maglev run --config DIR/<run>/scenario.in.yaml --out DIR/<run>``, at most ``jobs``
at a time, in ``jobs`` warm worker processes (:mod:`maglev_app.studies.sweep_worker`: imported and
warmed once, each run in it exactly as on the command line; a worker that dies fails only its
run, and is replaced).  A run directory whose ``summary.json`` is valid
(status ``completed`` or ``unstable``; for bus modes with its ``run.mcap``) is not rerun, so an
interrupted sweep resumes where it stopped.  A run that goes unstable keeps its summary (the
cause names the half magnet, x and t); a run that fails (crash, bad exit) gets a
``failure.json`` (exit code, wall-clock time, stderr tail) and a row with status ``failed``; a
failed run is retried when the sweep is started again.
"""

from __future__ import annotations

import csv
import json
import math
import os
import select
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import yaml

from maglev_cosim.scenario import SCENARIO_DIR, Scenario, scenario_fields

PAPER_SPEEDS_KMH = (18.0, 100.0, 200.0, 300.0, 400.0, 500.0, 600.0)
PAPER_E_FACTORS = (0.75, 1.0, 1.25, 1.5)
DONE_STATUSES = ("completed", "unstable")


@dataclass(frozen=True)
class RunSpec:
    """One run of the matrix: the scenario fields it sets and where it goes."""

    name: str
    speed_kmh: float
    E_factor: float
    scenario: dict  # fields of maglev_cosim.scenario.Scenario
    base_config: str | None = None  # scenario file the fields came from


def run_name(speed_kmh: float, E_factor: float) -> str:
    """Directory name of a run, e.g. ``v600_E0.75`` (sortable by speed)."""
    return (
        f"v{speed_kmh:03.0f}_E{E_factor:.2f}"
        if float(speed_kmh).is_integer()
        else f"v{speed_kmh:g}_E{E_factor:.2f}"
    )


def paper_duration_s(
    speed_kmh: float,
    span_m: float = 24.768,
    train_length_m: float = 78.0,
    rear_beams: int = 3,
    min_s: float = 3.0,
) -> float:
    """Duration [s] for the rear of the train to cross ``rear_beams`` elastic beams (at least
    ``min_s``).

    With a rigid approach the rear reaches the first beam after ``train_length_m``; so the
    front covers ``train_length_m + rear_beams * span_m`` (about 6 beams with the defaults).
    Rounded up to 0.5 s.
    """
    if not speed_kmh > 0:
        raise ValueError(f"speed_kmh = {speed_kmh!r} is out of range (0, inf)")
    t = (train_length_m + rear_beams * span_m) / (speed_kmh / 3.6)
    return max(min_s, math.ceil(t * 2.0) / 2.0)


def scenario_file_for(speed_kmh: float, scenario_dir: Path = SCENARIO_DIR) -> Path | None:
    """The package's scenario file of a paper speed (``paper_v600.yaml``), or None."""
    p = scenario_dir / f"paper_v{speed_kmh:03.0f}.yaml"
    return p if p.exists() else None


def read_sweep_file(path: str | Path) -> tuple[dict, list[float]]:
    """(scenario fields, E list) of a scenario file; the E list is ``sweep: E_factors`` (else the
    file's E).
    """
    raw = yaml.safe_load(Path(path).read_text()) or {}
    fields = scenario_fields(raw, path)
    es = (raw.get("sweep") or {}).get("E_factors") if "scenario" in raw else None
    if es is None:
        es = [fields.get("E_factor", 1.0)]
    return fields, [float(e) for e in es]


def plan(
    speeds: list[float] | None = None,
    E_factors: list[float] | None = None,
    duration_s: float | None = None,
    configs: list[str | Path] | None = None,
    overrides: dict | None = None,
    scenario_dir: Path = SCENARIO_DIR,
) -> list[RunSpec]:
    """The run matrix.

    Either ``configs`` (scenario files, each with its E list unless ``E_factors`` is given) or
    ``speeds`` x ``E_factors``; for a speed with a package scenario file that file's fields
    (duration, approach, ...) are the base.  ``duration_s`` and ``overrides`` replace fields.
    Every resulting scenario is validated here, before anything runs.
    """
    bases: list[tuple[dict, list[float], str | None]] = []
    if configs:
        for c in configs:
            f, es = read_sweep_file(c)
            bases.append((f, list(E_factors) if E_factors else es, str(c)))
    else:
        for v in speeds or PAPER_SPEEDS_KMH:
            p = scenario_file_for(float(v), scenario_dir)
            if p is not None:
                f, es = read_sweep_file(p)
            else:
                f, es = (
                    {"duration_s": paper_duration_s(float(v)), "extra_beams_behind": 1},
                    list(PAPER_E_FACTORS),
                )
            f["speed_kmh"] = float(v)
            bases.append((f, list(E_factors) if E_factors else es, str(p) if p else None))
    specs, seen = [], set()
    for f, es, src in bases:
        for e in es:
            d = dict(f)
            d["E_factor"] = float(e)
            if duration_s is not None:
                d["duration_s"] = float(duration_s)
            d.update(overrides or {})
            d.pop("mode", None)  # the sweep's --mode decides
            Scenario.from_dict(d, source=src or "<sweep>")  # validate now
            name = run_name(float(d["speed_kmh"]), float(e))
            if name in seen:
                raise ValueError(f"sweep: run {name} appears twice in the matrix")
            seen.add(name)
            specs.append(RunSpec(name, float(d["speed_kmh"]), float(e), d, src))
    return specs


def finished_summary(run_dir: Path, mode: str, record: bool = False) -> dict | None:
    """The run's summary if the run is finished (completed or unstable) and its data present (the
    bag unless ``mode`` is direct without ``record``), else None.
    """
    sp = run_dir / "summary.json"
    try:
        s = json.loads(sp.read_text())
    except (OSError, ValueError):
        return None
    if (
        not isinstance(s, dict)
        or s.get("status") not in DONE_STATUSES
        or "max_rel_gap_error" not in s
    ):
        return None
    if (mode != "direct" or record) and not (run_dir / "run.mcap").exists():
        return None
    if s.get("mode", mode) != mode:  # another mode's run (e.g. direct where single is asked)
        return None
    return s


# ---------------------------------------------------------------------- rows
ROW_FIELDS = (
    "name",
    "speed_kmh",
    "E_factor",
    "status",
    "stable",
    "duration_s",
    "simulated_s",
    "gap_rel_err_rear",
    "gap_rel_err_middle",
    "gap_rel_err_front",
    "dz_rear_mm",
    "dz_middle_mm",
    "dz_front_mm",
    "gap_min_mm",
    "gap_max_mm",
    "max_midspan_mm",
    "carbody_rms_acc_m_s2",
    "carbody_wk_rms_acc_m_s2",
    "comfort_iso2631",
    "fail_t_s",
    "fail_x_front_m",
    "unstable_cause",
    "error",
    "wall_time_s",
    "mode",
    "run_dir",
)


def _mm(v) -> float:
    return float(v) * 1e3 if v is not None else float("nan")


def summary_row(spec: RunSpec, run_dir: Path, summ: dict | None, failure: dict | None) -> dict:
    """One sweep row: the Fig. 9 metrics, comfort, outcome (and when/where an unstable run
    stopped).
    """
    row = {k: None for k in ROW_FIELDS}
    row.update(
        name=spec.name,
        speed_kmh=spec.speed_kmh,
        E_factor=spec.E_factor,
        duration_s=spec.scenario.get("duration_s"),
        run_dir=str(run_dir),
    )
    if summ is None:
        row.update(status="failed" if failure else "pending", stable=False)
        if failure:
            row.update(error=failure.get("error"), wall_time_s=failure.get("wall_time_s"))
        return row
    g, dz = summ.get("max_rel_gap_error", {}), summ.get("magnet_motion_amplitude_m", {})
    row.update(
        status=summ.get("status"),
        stable=bool(summ.get("stable")),
        simulated_s=summ.get("simulated_s"),
        gap_rel_err_rear=g.get("rear"),
        gap_rel_err_middle=g.get("middle"),
        gap_rel_err_front=g.get("front"),
        dz_rear_mm=_mm(dz.get("rear")),
        dz_middle_mm=_mm(dz.get("middle")),
        dz_front_mm=_mm(dz.get("front")),
        gap_min_mm=_mm(summ.get("gap_min_m")),
        gap_max_mm=_mm(summ.get("gap_max_m")),
        max_midspan_mm=_mm(summ.get("max_midspan_deflection_m")),
        carbody_rms_acc_m_s2=summ.get("carbody_rms_acc_m_s2"),
        carbody_wk_rms_acc_m_s2=summ.get("carbody_wk_rms_acc_m_s2"),
        comfort_iso2631=summ.get("carbody_comfort_iso2631"),
        unstable_cause=summ.get("unstable_cause"),
        error=summ.get("error"),
        wall_time_s=summ.get("wall_time_s"),
        mode=summ.get("mode"),
    )
    if not row["stable"]:
        # where the run stopped: the last recorded step, and the front of the train then
        t = float(summ.get("simulated_s") or 0.0)
        row["fail_t_s"] = t
        row["fail_x_front_m"] = (
            float(spec.scenario.get("x_front_start_m", 0.0)) + spec.speed_kmh / 3.6 * t
        )
    return row


def write_table(out: Path, rows: list[dict], meta: dict | None = None) -> tuple[Path, Path]:
    """``sweep.csv`` (lists joined by ';') and ``sweep.json`` (rows + meta)."""
    out.mkdir(parents=True, exist_ok=True)
    csv_p, json_p = out / "sweep.csv", out / "sweep.json"
    with open(csv_p, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=ROW_FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow(
                {
                    k: (
                        ";".join(f"{x:.6g}" if isinstance(x, float) else str(x) for x in v)
                        if isinstance(v, list)
                        else v
                    )
                    for k, v in r.items()
                }
            )
    json_p.write_text(json.dumps({"meta": meta or {}, "rows": rows}, indent=2, default=str))
    return csv_p, json_p


# ---------------------------------------------------------------------- running
#: a warm worker runs at most this many runs, then a fresh one takes over (bounds whatever a
#: long sweep might accumulate in one process)
WORKER_RUNS = 16


class _Worker:
    """A warm ``maglev run`` process (:mod:`maglev_app.studies.sweep_worker`)."""

    def __init__(self, python: str, env: dict, log: Path) -> None:
        self._log = open(log, "ab")
        self.proc = subprocess.Popen(
            [python, "-m", "maglev_app.studies.sweep_worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._log,
            env=env,
            bufsize=0,  # unbuffered: a line read stays in no buffer that select() cannot see
        )
        self.runs = 0

    def send(self, argv: list[str], log: Path) -> bool:
        """Hand the worker a run; False if it is gone (its stdin closed)."""
        self.runs += 1
        try:
            self.proc.stdin.write((json.dumps({"argv": argv, "log": str(log)}) + "\n").encode())
            self.proc.stdin.flush()
        except OSError:  # BrokenPipeError: the worker exited meanwhile
            return False
        return True

    def result(self) -> int | None:
        """The exit code of the run sent last once it ended (the worker's own if it died), else
        None.
        """
        while select.select([self.proc.stdout], [], [], 0)[0]:
            line = self.proc.stdout.readline()
            if not line:  # the worker died
                return self.proc.wait() or 1
            try:
                msg = json.loads(line)
            except ValueError:  # not ours (a library printing on stdout while warming up)
                continue
            if isinstance(msg, dict) and "rc" in msg:
                return int(msg["rc"])
        return None

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def close(self, timeout_s: float = 30.0) -> None:
        """End the worker: EOF on its stdin, then wait (killed after ``timeout_s``)."""
        try:
            self.proc.stdin.close()
        except OSError:
            pass
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.proc.stdout.close()
        self._log.close()


@dataclass
class _Running:
    spec: RunSpec
    worker: _Worker
    started: float
    log: Path


@dataclass
class SweepResult:
    rows: list[dict]
    wall_time_s: float
    ran: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def _command(
    run_dir: Path, mode: str, record: bool = False, bag_thread: bool = False
) -> list[str]:
    """``maglev`` arguments of one run of the sweep (``record``: ``--record``, direct mode;
    ``bag_thread``: the run's thread writes its bag).
    """
    return [
        "run",
        "--config",
        str(run_dir / "scenario.in.yaml"),
        "--mode",
        mode,
        *(["--record"] if record else []),
        *(["--bag-writer", "thread"] if bag_thread else []),
        "--out",
        str(run_dir),
        "--overwrite",
        "--quiet",
    ]


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class _Sweep:
    """The runs of one sweep in flight: start, reap, report."""

    def __init__(
        self,
        out: Path,
        mode: str,
        jobs: int,
        python: str,
        say: Callable[[str], None],
        n_all: int,
        record: bool = False,
    ):
        #: direct runs also record their bag (``maglev run --record``)
        self.record = record
        self.out, self.mode, self.jobs, self.python, self.say, self.n_all = (
            out,
            mode,
            jobs,
            python,
            say,
            n_all,
        )
        self.summaries: dict[str, dict | None] = {}
        self.failures: dict[str, dict | None] = {}
        self.running: list[_Running] = []
        self.walls: list[float] = []
        self.t0 = time.monotonic()
        self.env = dict(os.environ)
        self.env.setdefault(
            "OMP_NUM_THREADS", "1"
        )  # each run is one process: no oversubscription of the cores
        self.env.setdefault("OPENBLAS_NUM_THREADS", "1")
        self.idle: list[_Worker] = []

    def _command(self, d: Path) -> list[str]:
        # a run's bag is written by a child process where a core is idle; with every core busy
        # with runs, a writer process per run cost 12-25 % in a recorded sweep (measured), so the
        # run's own thread writes it
        bag_thread = self.mode == "single" or self.record
        bag_thread = bag_thread and 2 * self.jobs > (os.cpu_count() or 1)
        return _command(d, self.mode, self.record, bag_thread)

    def _worker(self) -> _Worker:
        """An idle warm worker, or a new one."""
        while self.idle:
            w = self.idle.pop()
            if w.alive:
                return w
            w.close()
        return _Worker(self.python, self.env, self.out / "logs" / "workers.log")

    def start(self, s: RunSpec) -> None:
        d = self.out / s.name
        d.mkdir(parents=True, exist_ok=True)
        (d / "failure.json").unlink(missing_ok=True)
        (d / "scenario.in.yaml").write_text(yaml.safe_dump(s.scenario, sort_keys=True))
        log = self.out / "logs" / f"{s.name}.log"
        log.parent.mkdir(exist_ok=True)
        log.write_text("")
        w, cmd = self._worker(), self._command(d)
        if not w.send(cmd, log):  # it died while idle
            w.close()
            w = self._worker()
            w.send(cmd, log)
        self.running.append(_Running(s, w, time.monotonic(), log))
        self.say(f"[start] {s.name} ({s.scenario.get('duration_s')} s sim) pid {w.proc.pid}")

    def wait(self, timeout_s: float) -> None:
        """Until a running run's worker says something (a run ended), at most ``timeout_s``
        (a fixed sleep here cost each run ~half of it, measured with 0.2 s).
        """
        outs = [r.worker.proc.stdout for r in self.running]
        if outs:
            select.select(outs, [], [], timeout_s)
        else:
            time.sleep(timeout_s)

    def reap(self, queued: int) -> None:
        """Collect every finished run's outcome."""
        for r in list(self.running):
            rc = r.worker.result()
            if rc is None:
                continue
            self.running.remove(r)
            # a run that was interrupted (130) ends its worker too: never hand it another
            if rc != 130 and r.worker.alive and r.worker.runs < WORKER_RUNS:
                self.idle.append(r.worker)
            else:
                r.worker.close()
            wall = time.monotonic() - r.started
            self.walls.append(wall)
            self._report(r, self._outcome(r, rc, wall), wall, queued)

    def _outcome(self, r: _Running, rc: int, wall: float) -> str:
        d = self.out / r.spec.name
        summ = finished_summary(d, self.mode, self.record)
        self.summaries[r.spec.name] = summ
        if summ is not None:
            return summ["status"] + (
                "" if summ.get("stable") else f": {summ.get('unstable_cause')}"
            )
        tail = r.log.read_text()[-2000:] if r.log.exists() else ""
        if not tail.strip():  # the worker failed outside the run (start-up): its own log
            wlog = self.out / "logs" / "workers.log"
            tail = f"(no output of the run; the worker's log {wlog}:)\n" + (
                wlog.read_text()[-1500:] if wlog.exists() else ""
            )
        fail = {
            "status": "failed",
            "exit_code": rc,
            "run_dir": str(d),
            "wall_time_s": wall,
            "when_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "error": f"maglev run exited with {rc}: " + (tail.strip().splitlines() or [""])[-1],
            "log_tail": tail,
        }
        (d / "failure.json").write_text(json.dumps(fail, indent=2))
        self.failures[r.spec.name] = fail
        return f"FAILED (exit {rc}; see {r.log})"

    def _report(self, r: _Running, what: str, wall: float, queued: int) -> None:
        left = queued + len(self.running)
        eta = (
            (sum(self.walls) / len(self.walls)) * left / self.jobs if self.walls else float("nan")
        )
        self.say(
            f"[{len(self.summaries)}/{self.n_all}] {r.spec.name} {what} ({wall:.0f} s wall) | "
            "elapsed "
            f"{_fmt_s(time.monotonic() - self.t0)}, running {len(self.running)}, queued {queued}, "
            f"ETA {_fmt_s(eta) if math.isfinite(eta) else '?'}"
        )

    def stop_all(self) -> None:
        for r in self.running:
            r.worker.proc.terminate()  # the run stops in order and closes its MCAP
        for w in [r.worker for r in self.running] + self.idle:
            w.close()
        self.idle.clear()


def _checked_jobs(mode: str, jobs: int | None, record: bool) -> int:
    """The number of jobs (default: the cores); ``ValueError`` naming a bad argument."""
    if mode not in ("single", "processes", "direct"):
        raise ValueError(f"mode = {mode!r}; allowed: ['single', 'processes', 'direct']")
    if record and mode != "direct":
        raise ValueError(f"record: direct mode only (mode {mode!r} always records)")
    jobs = int(jobs or os.cpu_count() or 1)
    if jobs < 1:
        raise ValueError(f"jobs = {jobs} is out of range [1, inf)")
    return jobs


def run_sweep(
    specs: list[RunSpec],
    out: str | Path,
    jobs: int | None = None,
    mode: str = "single",
    progress: Callable[[str], None] | None = print,
    python: str = sys.executable,
    poll_s: float = 0.2,
    record: bool = False,
) -> SweepResult:
    """Run the matrix ``specs`` into ``out/<name>/`` with at most ``jobs`` runs at a time;
    ``record``: direct runs record their bags too (``maglev run --mode direct --record``).

    Returns every run's row (finished before, completed now, unstable, failed), in matrix order.
    """
    jobs = _checked_jobs(mode, jobs, record)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sw = _Sweep(out, mode, jobs, python, progress or (lambda _m: None), len(specs), record)
    todo, skipped = [], []
    for s in specs:
        done = finished_summary(out / s.name, mode, record)
        if done is not None:
            sw.summaries[s.name] = done
            skipped.append(s.name)
        else:
            todo.append(s)
    if skipped:
        sw.say(f"sweep: {len(skipped)} of {len(specs)} runs already finished (not rerun)")
    queue = list(todo)
    try:
        while queue or sw.running:
            while queue and len(sw.running) < jobs:
                sw.start(queue.pop(0))
            sw.wait(poll_s)
            sw.reap(len(queue))
    except BaseException:  # Ctrl-C or an error of the sweep itself: stop the runs in order
        sw.stop_all()
        raise
    for w in sw.idle:
        w.close()
    rows = [
        summary_row(s, out / s.name, sw.summaries.get(s.name), sw.failures.get(s.name))
        for s in specs
    ]
    return SweepResult(rows, time.monotonic() - sw.t0, ran=[s.name for s in todo], skipped=skipped)
