"""Rule resources from measured jobs: the line through a rule's jobs, its coverage of every
measured job, scaling with the sensors and the sequence, and every rule of the workflow known."""

from __future__ import annotations

import re

import pandas as pd
import pytest

from tests.conftest import REPO
from xdmap import resources
from xdmap.config import load_config

CONFIGS = {"ci": load_config(REPO / "config" / "ci.yaml"), "default": load_config(REPO / "config" / "config.yaml"),
           "memory": load_config(REPO / "config" / "memory.yaml")}
WHOLE = ("one", "all_frames", "all_frames_points")


def test_the_line_through_known_jobs_is_raised_to_the_most_costly(monkeypatch):
    jobs = pd.DataFrame({"rule": "fit_map", "config": "x", "job": ["a", "b", "c"], "frames": [100, 200, 200],
                         "all_frames": 500, "points": 1e6, "pixels": 0, "max_rss_mb": [300.0, 500.0, 520.0],
                         "s": [10.0, 20.0, 20.0]})
    monkeypatch.setattr(resources, "measured", lambda: jobs)
    resources.line.cache_clear()
    try:
        # fit_map's memory grows with frames x Mpoints, its time with frames x (Mpoints + Mpixels):
        # least squares 90 + 2.1 x, and the job at 520 lies 10 above it
        a, b = resources.line("fit_map", "max_rss_mb")
        assert b == pytest.approx(2.1) and a == pytest.approx(100.0, abs=1e-6)
        assert all(a + b * x >= y - 1e-9 for x, y in zip([100, 200, 200], [300, 500, 520]))
        assert resources.line("fit_map", "s") == pytest.approx((0.0, 0.1), abs=1e-9)
    finally:
        resources.line.cache_clear()


@pytest.mark.parametrize("name", CONFIGS)
def test_every_measured_job_fits_in_what_its_rule_gets(name):
    config = CONFIGS[name]
    jobs = resources.measured()
    jobs = jobs[jobs["config"] == name]
    assert len(jobs) > 0
    for job in jobs.itertuples():
        seq = next((p for p in job.job.split("/") if p in config["sequences"]), None)
        seq = seq if resources.SIZES[job.rule][0] not in WHOLE else None
        assert resources.mem_mb(job.rule, config, seq) >= job.max_rss_mb, job
        if job.rule not in ("train",):  # a training job's time is the config's runtime_min (its steps)
            assert resources.runtime_min(job.rule, config, seq) * 60 >= job.s, job


def test_needs_grow_with_the_sensor_and_the_sequence():
    config = CONFIGS["default"]
    frames = {s: resources.frames_of(config, s) for s in config["sequences"]}
    assert 380 < frames["seq2"] < frames["seq1"] < 620  # measured: 409 and 582 frames
    bigger = load_config(REPO / "config" / "config.yaml")
    bigger["sensors"]["lidar"].update(rows=128, columns=1812)
    for rule in ("render_labels", "fit_map", "odometry"):  # (network_inputs: flat, its default rows predate streaming)
        assert resources.mem_mb(rule, bigger, "seq1") > resources.mem_mb(rule, config, "seq1")
        assert resources.mem_mb(rule, config, "seq1") >= resources.mem_mb(rule, config, "seq2")
    assert resources.mem_mb("effective_config", bigger) == resources.mem_mb("effective_config", config)


def test_a_streamed_stage_needs_the_same_memory_for_any_sequence_length():
    config = CONFIGS["default"]
    frames = {s: resources.frames_of(config, s) for s in config["sequences"]}
    longest, shortest = max(frames, key=frames.get), min(frames, key=frames.get)
    def memory_size(rule, seq):  # the size a rule's memory line is read at (before headroom and rounding)
        return resources._sizes(config, rule, seq)[0]

    for rule in ("render_labels", "label_quality", "label_breakdown", "export_labels", "network_inputs", "train",
                 "evaluate"):
        assert memory_size(rule, longest) == memory_size(rule, shortest) > 0, rule
        assert resources.mem_mb(rule, config, longest) == resources.mem_mb(rule, config, shortest), rule
    assert memory_size("render_labels", longest) < resources._sizes(config, "render_labels", longest)[1]  # time grows
    assert memory_size("fit_map", longest) > memory_size("fit_map", shortest)  # its observations do grow


def test_every_rule_of_the_workflow_has_a_size_and_measured_jobs():
    rules = set()
    for path in (REPO / "workflow" / "rules").glob("*.smk"):
        if path.name != "studies.smk":  # the study declares its own (README)
            rules |= set(re.findall(r"^\s*rule (\w+):", path.read_text(), flags=re.M))
    assert rules == set(resources.SIZES)
    assert set(resources.measured()["rule"]) | set(resources.LINE_OF) == rules
    assert set(resources.LINE_OF.values()) <= set(resources.measured()["rule"])
    text = "".join(p.read_text() for p in (REPO / "workflow" / "rules").glob("*.smk") if p.name != "studies.smk")
    assert "mem_mb=4000" not in text and "mem_mb=2000" not in text


def test_unknown_rule_is_an_error():
    with pytest.raises(KeyError, match="no size of rule 'nonsense'"):
        resources.mem_mb("nonsense", CONFIGS["ci"])


def test_a_map_fitted_in_worker_processes_gets_their_memory():
    config = load_config(REPO / "config" / "config.yaml")
    config["mapping"]["threads"] = 1
    one = resources.mem_mb("fit_map", config, "seq1")
    config["mapping"]["threads"] = 4
    assert resources.mem_mb("fit_map", config, "seq1") - one >= 4 * 256 - resources.MEM_STEP_MB
    assert resources.workers_mb("render_labels", config) == 0.0


def test_an_imported_sequence_is_sized_by_its_scans_in_the_download_and_kitti360s_sensor(tmp_path):
    config = load_config(REPO / "config" / "kitti360.yaml")
    spec = config["sequences"]["k360_00"]["kitti360"]
    data = tmp_path / "data_3d_raw" / spec["drive"] / "velodyne_points" / "data"
    data.mkdir(parents=True)
    for frame in (3, 4, 5, 9, 20):
        (data / f"{frame:010d}.bin").write_bytes(b"")
    (data / "notes.txt").write_text("not a scan")
    spec.update(root=str(tmp_path), first=4, last=9)
    resources.kitti360_scans.cache_clear()
    assert resources.frames_of(config, "k360_00") == 3.0
    spec.update(first=None, last=None)
    assert resources.frames_of(config, "k360_00") == 5.0
    spec["root"] = str(tmp_path / "elsewhere")  # not downloaded yet: the import names what is missing
    assert resources.frames_of(config, "k360_00") == 0.0
    assert resources.sensor_sizes(config, "k360_00") == (64 * 2048, 1408 * 376) == resources.sensor_sizes(config)
    spec.update(root=str(tmp_path), first=4, last=9)
    longer = load_config(REPO / "config" / "kitti360.yaml")
    longer["sequences"]["k360_00"]["kitti360"].update(root=str(tmp_path))
    # the import's time grows with the scans (5 against 3), its memory is one scan's
    time, memory = (lambda c: resources._sizes(c, "import_kitti360", "k360_00")[1]), \
        (lambda c: resources._sizes(c, "import_kitti360", "k360_00")[0])
    assert time(longer) == pytest.approx(time(config) * 5 / 3) and memory(longer) == memory(config) > 0


def test_every_rule_belongs_to_one_stage_of_the_summary():
    stages = [rule for rules in resources.STAGES.values() for rule in rules]
    assert sorted(stages) == sorted(resources.SIZES) and len(stages) == len(set(stages))


def test_the_run_summary_adds_up_each_stage_and_spans_it_from_start_to_end(tmp_path):
    """Known answers: three jobs of two stages and one study job, their end times set."""
    import os

    header = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
    jobs = {"train/semantic2d/a/seed0.tsv": (100.0, 80.0, 900.0, 1_000.0),  # s, cpu_time, max_rss, end
            "train/semantic2d/b/seed0.tsv": (60.0, 50.0, 700.0, 1_030.0),
            "detect/seq1.tsv": (30.0, 12.0, 200.0, 880.0),
            "learning_curve_train/x.tsv": (6.0, 6.0, 100.0, 1_100.0)}
    for name, (s, cpu, rss, end) in jobs.items():
        path = tmp_path / "benchmarks" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(header + f"{s}\t0:00:00\t{rss}\t0\t0\t0\t0\t0\t0\t{cpu}\n")
        os.utime(path, (end, end))
    table = resources.summary(tmp_path).set_index("stage")
    assert list(table.index) == ["detection", "training", "studies", "total"]
    assert table.loc["training", "jobs"] == 2 and table.loc["training", "cpu_min"] == pytest.approx(130 / 60)
    assert table.loc["training", "job_min"] == pytest.approx(160 / 60)
    assert table.loc["training", "span_min"] == pytest.approx((1_030 - 900) / 60)  # b ends last, a starts first
    assert table.loc["training", "peak_mb"] == 900.0
    assert table.loc["total", "span_min"] == pytest.approx((1_100 - 850) / 60) and table.loc["total", "jobs"] == 4
    (tmp_path / "benchmarks" / "detect" / "seq1.tsv").write_text("s\n")
    with pytest.raises(ValueError, match=r"seq1.tsv: field 'columns': expected a Snakemake benchmark row"):
        resources.summary(tmp_path)


def test_every_job_rule_of_the_studies_declares_its_resources():
    """A job without resources gets Snakemake's defaults on a cluster; only the study's target
    rule, which runs nothing, may lack them."""
    text = (REPO / "workflow" / "rules" / "studies.smk").read_text()
    bodies = re.split(r"\n(?=rule \w+:)", text)
    missing = [re.match(r"rule (\w+):", b).group(1) for b in bodies
               if b.startswith("rule ") and "script:" in b and "resources:" not in b]
    assert missing == []


def test_the_summary_command_says_in_one_line_that_a_folder_holds_no_run(tmp_path, capsys):
    assert resources.main(["summary", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == (f"resources summary: {tmp_path}: no benchmark file under benchmarks/ "
                                               "(expected a run's results folder)")
