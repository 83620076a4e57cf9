"""A progress line per stage of a run (simulation, poses, maps, labels, training, ...), from
Snakemake's own log events: ``snakemake --cores 2 --logger xdmap`` (the logger plugin in
``snakemake_logger_plugin_xdmap`` feeds :class:`StageProgress`).

Snakemake's "N of M steps done" counts every job alike; a run of the default config spends its
first quarter hour simulating and its last hour training, so the line says which stage is at
work and how far it is: at each stage's first finished job, at each further tenth of its
jobs, and when it is done, with the minutes since its first job started. Stages are those of
:func:`xdmap.resources.stage_of` (a rule of no stage counts as ``studies``); the target-only rule
``all`` counts in none.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from xdmap.resources import STAGE_ORDER, stage_of

TARGET_RULES = ("all",)


class StageProgress:
    """Counts the planned and finished jobs of each stage and writes a line at each step.
    write: called with each line; clock: seconds (monotonic), for the minutes a stage took."""

    def __init__(self, write: Callable[[str], None], clock: Callable[[], float] = time.monotonic,
                 stamp: Callable[[], str] = lambda: time.strftime("%H:%M:%S")):
        self.write, self.clock, self.stamp = write, clock, stamp
        self.total: dict[str, int] = {}
        self.done: dict[str, int] = {}
        self.started: dict[str, float] = {}
        self.rule_of: dict[int, str] = {}

    @staticmethod
    def stage(rule: str) -> str | None:
        return None if rule in TARGET_RULES else stage_of(rule)

    def plan(self, stats: dict[str, int]) -> None:
        """The run's jobs per rule (Snakemake's job stats, 'total' among them). The same plan
        again before any job finished (a dry run states it twice) says nothing new."""
        total: dict[str, int] = {}
        for rule, n in stats.items():
            stage = self.stage(rule) if rule != "total" else None
            if stage is not None:
                total[stage] = total.get(stage, 0) + int(n)
        total = {s: total[s] for s in STAGE_ORDER if s in total}
        if total == self.total and not any(self.done.values()):
            return
        self.total, self.done, self.started = total, dict.fromkeys(total, 0), {}
        if self.total:
            self.write(f"[{self.stamp()}] stages: " + ", ".join(f"{s} {n}" for s, n in self.total.items())
                       + f" jobs ({sum(self.total.values())} in all)")

    def job_started(self, jobid: int, rule: str) -> None:
        self.rule_of[int(jobid)] = rule
        stage = self.stage(rule)
        if stage is not None:
            self.started.setdefault(stage, self.clock())

    def job_finished(self, jobid: int) -> None:
        rule = self.rule_of.pop(int(jobid), None)
        stage = None if rule is None else self.stage(rule)
        if stage is None or stage not in self.total:
            return
        before = self.done[stage]
        self.done[stage] = done = before + 1
        total = self.total[stage]
        if done == 1 or done == total or 10 * done // total > 10 * before // total:
            self.write(self.line(stage))

    def line(self, stage: str) -> str:
        done, total = self.done[stage], self.total[stage]
        minutes = (self.clock() - self.started.get(stage, self.clock())) / 60.0
        all_done, all_total = sum(self.done.values()), sum(self.total.values())
        what = (f"done, {total} job{'s' if total > 1 else ''} in {minutes:.1f} min" if done == total else
                f"{done}/{total} jobs ({100 * done // total}%), {minutes:.1f} min so far")
        return f"[{self.stamp()}] {stage}: {what} · run {all_done}/{all_total} ({100 * all_done // all_total}%)"
