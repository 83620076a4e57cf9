"""Snakemake logger plugin ``xdmap``: ``snakemake --cores 2 --logger xdmap`` adds a progress
line per stage of the XD-MAP workflow to Snakemake's own output (:mod:`xdmap.progress`).

Snakemake finds it by its module name (``snakemake_logger_plugin_`` + name) among the installed
packages and imports it at every start, so the module imports nothing of xdmap until the
handler is made. Its lines go through Snakemake's own logger, whose stream handler it leaves in
place.
"""

from __future__ import annotations

from dataclasses import dataclass
from logging import LogRecord

from snakemake_interface_logger_plugins.base import LogHandlerBase
from snakemake_interface_logger_plugins.common import LogEvent
from snakemake_interface_logger_plugins.settings import LogHandlerSettingsBase


@dataclass
class LogHandlerSettings(LogHandlerSettingsBase):
    """No settings."""


class LogHandler(LogHandlerBase):
    def __post_init__(self) -> None:
        # imported here: Snakemake imports every logger plugin at its start, used or not
        from xdmap.progress import StageProgress

        self.progress = StageProgress(self._write)

    @staticmethod
    def _write(line: str) -> None:
        # through Snakemake's logger: its stream handler prints the line in turn with its own
        # (written here, from the plugins' queue thread, the two would interleave mid-line); the
        # record, without an event, comes back to this handler and is ignored
        from snakemake.logging import logger

        logger.info(line)

    def emit(self, record: LogRecord) -> None:
        event = getattr(record, "event", None)
        if event == LogEvent.RUN_INFO and isinstance(getattr(record, "stats", None), dict):
            self.progress.plan(record.stats)
        elif event == LogEvent.JOB_INFO and getattr(record, "rule_name", None) is not None:
            self.progress.job_started(record.jobid, record.rule_name)
        elif event == LogEvent.JOB_FINISHED:
            self.progress.job_finished(record.job_id)

    @property
    def writes_to_stream(self) -> bool:
        return False  # Snakemake keeps its own stream handler; these lines go beside it

    @property
    def writes_to_file(self) -> bool:
        return False

    @property
    def has_filter(self) -> bool:
        return True

    @property
    def has_formatter(self) -> bool:
        return True

    @property
    def needs_rulegraph(self) -> bool:
        return False
