"""Worker processes give the results of one process: the map's elements fitted side by side,
from a script without a main guard (as Snakemake runs its scripts)."""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np

from tests.mapping_scenes import cylinder_evidence, observations_of, plate_evidence
from xdmap import labels, parallel
from xdmap.mapping.build import MapParams, evidence, fit_elements

REPO = Path(__file__).resolve().parents[1]


def _work() -> list:
    """Five elements (two poles, a light, two signs) as detections of 6 views each."""
    items = [(labels.POLE, cylinder_evidence(r=0.1)[0]), (labels.POLE, cylinder_evidence(r=0.12, seed=3)[0]),
             (labels.TRAFFIC_LIGHT, cylinder_evidence(r=0.18, z0=3.0, z1=3.9)[0]),
             (labels.TRAFFIC_SIGN, plate_evidence("triangle")[0]), (labels.TRAFFIC_SIGN, plate_evidence("circle")[0])]
    work = []
    for k, (label, ev) in enumerate(items):
        members = observations_of(ev, label, 6, np.array([100.0 * k, 0.0, 0.0]), 6 * k)
        work.append((members, evidence(members)))
    return work


def test_elements_fitted_by_spawned_processes_from_a_guardless_script_equal_one_process(tmp_path):
    work = _work()
    (tmp_path / "work.pkl").write_bytes(pickle.dumps(work))
    script = tmp_path / "fit.py"
    script.write_text(textwrap.dedent(f"""
        # no `if __name__ == "__main__"`: a spawned child that re-ran this would append a line
        import os, pickle
        from pathlib import Path
        from xdmap import parallel
        from xdmap.mapping import build
        here = Path({str(tmp_path)!r})
        with open(here / "ran.txt", "a") as f:
            f.write("ran\\n")
        work = pickle.loads((here / "work.pkl").read_bytes())
        build.ELEMENTS_PER_PROCESS = 2  # five elements: two processes
        out = build.fit_elements(work, build.MapParams(), 2)
        pids = set(parallel.starmap(os.getpid, [()] * 8, 2))
        env = [os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")]
        (here / "out.pkl").write_bytes(pickle.dumps((out, env, len(pids), os.getpid() in pids)))
    """))
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "src"), str(REPO), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "ran.txt").read_text() == "ran\n"  # the children did not run the script again
    out, env_after, n_pids, parent_worked = pickle.loads((tmp_path / "out.pkl").read_bytes())
    assert env_after == [None, None]  # the one-thread settings were for the children only
    assert n_pids >= 1 and not parent_worked  # worker processes did the work
    here = fit_elements(work, MapParams(), 1)
    assert len(out) == len(here) == 5
    for (fit_a, costs_a, reason_a), (fit_b, costs_b, reason_b) in zip(out, here):
        assert reason_a == reason_b == "" and costs_a == costs_b
        assert fit_a == fit_b  # every parameter, sigma and cost, bit for bit


def test_starmap_keeps_the_order_and_runs_in_place_for_one_worker():
    items = [(np.arange(k + 1.0),) for k in range(7)]
    assert parallel.starmap(np.sum, items, 1) == [float(k * (k + 1) / 2) for k in range(7)]
    assert parallel.starmap(np.sum, [], 4) == []
