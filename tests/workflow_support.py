"""The Snakemake runs of the integration tests: one command line, timeouts scaled from a measured
run, and the ci workflow run once per test session in the background (tests/conftest.py starts it
when a collected test needs it, so that the unit tests run beside it on the other core).

A timeout that ends a run fails its test saying so, with the time it allowed and how that was
scaled, instead of erroring every test that reads the run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = Path(sys.executable).with_name("snakemake")
CI_CONFIG = REPO / "config" / "ci.yaml"

# The ci workflow's wall time on 2 cores with the unit tests beside it, as `make test` printed it
# ("ci run: 603 s") on a quiet 2-core machine at the commit that introduced this constant.
MEASURED_CI_RUN_S = 603.0
# Every timeout is this many times what it scales from; XDMAP_TEST_TIMEOUT_FACTOR sets another.
FACTOR = float(os.environ.get("XDMAP_TEST_TIMEOUT_FACTOR", "4"))


def command(workdir: Path, *args: str, config: Path = CI_CONFIG) -> list[str]:
    """The snakemake command line of a test: the checkout's Snakefile run in ``workdir``."""
    return [str(SNAKEMAKE), "--snakefile", str(REPO / "Snakefile"), "--directory", str(workdir),
            "--configfile", str(config), "--cores", "2", *args]


def ci_run_timeout() -> float:
    """What the ci run may take: FACTOR times its measured wall time."""
    return FACTOR * MEASURED_CI_RUN_S


def timeout_after(run_s: float) -> float:
    """What a later run of the ci workflow, whole or a part of it, may take: FACTOR times the
    session's own ci run (``run_s``), so that a slower machine scales every limit with it."""
    return FACTOR * max(run_s, 60.0)


def _why(what: str, limit: float, basis: str) -> str:
    return (f"{what} took longer than {limit:.0f} s ({FACTOR:g} x {basis}); "
            f"set XDMAP_TEST_TIMEOUT_FACTOR to allow more on a slower machine")


def snakemake(workdir: Path, *args: str, config: Path = CI_CONFIG, timeout: float | None = None,
              basis: str = "") -> subprocess.CompletedProcess:
    """Run snakemake to its end; past ``timeout`` (default: the ci run's) the test fails, saying so."""
    limit = ci_run_timeout() if timeout is None else timeout
    try:
        return subprocess.run(command(workdir, *args, config=config), capture_output=True, text=True, timeout=limit)
    except subprocess.TimeoutExpired:
        pytest.fail(_why(f"snakemake {' '.join(args) or '(all)'} in {workdir}", limit,
                         basis or f"the {MEASURED_CI_RUN_S:.0f} s measured for the ci run"), pytrace=False)


def planned_jobs(output: str) -> dict[str, int]:
    """Jobs per rule from the 'Job stats' table of a Snakemake (dry) run."""
    table = output.split("Job stats:", 1)[1].split("\n\n", 1)[0]
    rows = [line.split() for line in table.strip().splitlines()[2:]]
    return {rule: int(n) for rule, n in rows if rule != "total"}


@dataclass(frozen=True)
class FinishedRun:
    """A finished ci run: its folder and its wall time (s)."""

    path: Path
    seconds: float

    @property
    def log(self) -> Path:
        """Snakemake's output of the run (stdout and stderr), beside its folder."""
        return self.path.parent / f"{self.path.name}.log"


class BackgroundRun:
    """The ci workflow started now in ``workdir``, its output in ``workdir`` + ``.log`` beside it,
    with the progress line per stage of ``--logger xdmap``. Its wall time is taken when it exits,
    not when a test first waits for it."""

    def __init__(self, workdir: Path):
        self.workdir = workdir
        self.log = workdir.parent / f"{workdir.name}.log"
        self.started = time.monotonic()
        self.ended: float | None = None
        with open(self.log, "w") as out:
            self.proc = subprocess.Popen(command(workdir, "--logger", "xdmap"), stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)
        self._watcher = threading.Thread(target=self._watch, daemon=True)
        self._watcher.start()
        self._result: FinishedRun | str | None = None

    def _watch(self) -> None:
        self.proc.wait()
        self.ended = time.monotonic()

    @property
    def finished(self) -> FinishedRun | None:
        """The run if a test waited for it and it succeeded."""
        return self._result if isinstance(self._result, FinishedRun) else None

    def wait(self) -> FinishedRun:
        """The finished run; the test fails (each test that asks, with the same message) if it
        failed or ran past its timeout."""
        if self._result is None:
            limit = ci_run_timeout()
            self._watcher.join(timeout=max(limit - (time.monotonic() - self.started), 1.0))
            if self._watcher.is_alive():
                self.stop()
                self._result = _why("the ci run", limit, f"the {MEASURED_CI_RUN_S:.0f} s measured for it")
            elif self.proc.returncode == 0:
                self._result = FinishedRun(self.workdir, self.ended - self.started)
            else:
                self._result = (f"the ci run failed (exit {self.proc.returncode}); the end of {self.log}:\n"
                                + self.log.read_text()[-4000:])
        if isinstance(self._result, str):
            pytest.fail(self._result, pytrace=False)
        return self._result

    def stop(self) -> None:
        """End the run and its jobs (at the session's end, if no test waited for it)."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=60)
