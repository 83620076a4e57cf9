"""Logging for workflow scripts: everything, progress bars included, goes to the rule's log file.

A job stopped with SIGTERM (Snakemake's process group, a user, a cluster's scheduler) ends with
a :class:`Stopped` exception instead of Python's silent default: its writers remove their
temporaries on the way out, and the log says why the job ended.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
from pathlib import Path


class Stopped(SystemExit):
    """The job received SIGTERM."""


def _stop_on_sigterm(owner: int):
    def stop(signum, frame):
        if os.getpid() != owner:  # a forked worker: die as without the handler
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        raise Stopped(f"stopped by {signal.Signals(signum).name}: its temporaries are removed and its outputs not "
                      "written; a rerun redoes the job (a training job resumes from its last checkpoint)")

    return stop


def to_file(path: str | Path, level: int = logging.INFO) -> None:
    """Send the logging module and stderr (tqdm writes there) to ``path``, and turn SIGTERM into
    :class:`Stopped`, whose message ends the log."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    stream = open(path, "a", buffering=1)  # noqa: SIM115 - lives as long as the script
    sys.stderr = stream
    logging.basicConfig(level=level, stream=stream, force=True,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    signal.signal(signal.SIGTERM, _stop_on_sigterm(os.getpid()))
