"""The progress line per stage (xdmap.progress, the `--logger xdmap` plugin): counts by value on
hand-made events; the ci run's own lines are checked in tests/test_workflow.py."""

from __future__ import annotations

from xdmap.progress import StageProgress


def _progress():
    lines, now = [], [0.0]
    progress = StageProgress(lines.append, clock=lambda: now[0], stamp=lambda: "T")
    return progress, lines, now


def test_stages_are_planned_in_pipeline_order_and_the_target_rule_counts_in_none():
    progress, lines, _ = _progress()
    progress.plan({"train": 3, "all": 1, "resolution_drive": 2, "simulate_frames": 4, "build_city": 1, "total": 11})
    assert progress.total == {"simulation": 5, "training": 3, "studies": 2}
    assert lines == ["[T] stages: simulation 5, training 3, studies 2 jobs (10 in all)"]
    progress.plan({"train": 3, "all": 1, "resolution_drive": 2, "simulate_frames": 4, "build_city": 1, "total": 11})
    assert len(lines) == 1  # the same plan again (a dry run logs it twice): no second line


def test_a_line_at_the_first_job_each_further_tenth_and_the_end_of_a_stage():
    progress, lines, now = _progress()
    progress.plan({"render_labels": 20, "train": 1, "all": 1, "total": 22})
    lines.clear()
    for k in range(20):
        progress.job_started(k, "render_labels")
    progress.job_started(99, "all")
    for k in range(20):
        now[0] = 60.0 * (k + 1)
        progress.job_finished(k)
    progress.job_finished(99)  # the target rule: no line
    assert len(lines) == 11  # jobs 1, 2 (a tenth), 4, 6, ..., 18, then 20: done
    assert lines[0] == "[T] labels: 1/20 jobs (5%), 1.0 min so far · run 1/21 (4%)"
    assert lines[1] == "[T] labels: 2/20 jobs (10%), 2.0 min so far · run 2/21 (9%)"
    assert lines[-1] == "[T] labels: done, 20 jobs in 20.0 min · run 20/21 (95%)"
    progress.job_started(20, "train")
    now[0] = 1500.0
    progress.job_finished(20)
    assert lines[-1] == "[T] training: done, 1 job in 5.0 min · run 21/21 (100%)"


def test_an_unknown_job_or_a_replan_counts_nothing_twice():
    progress, lines, _ = _progress()
    progress.plan({"detect": 2, "total": 2})
    progress.job_finished(7)  # never started: ignored
    progress.job_started(1, "detect")
    progress.job_finished(1)
    progress.job_finished(1)  # finished twice: counted once
    assert progress.done == {"detection": 1}
    progress.plan({"detect": 1, "total": 1})  # a new plan starts from nothing
    assert progress.done == {"detection": 0} and progress.total == {"detection": 1}
