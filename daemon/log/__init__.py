"""The run log: fixed-size tick records, the shared-memory ring, the logger process,
MCAP writing and bulk reading (DESIGN.md §6–7, docs/log-format.md).

- :class:`RunLog` — the loop's handle (``start``, ``push_tick``, ``push_event``,
  ``logger_ok``, ``close``), in :mod:`daemon.log.run_log`;
- :func:`read_log` — every tick of a log as one numpy array, in :mod:`daemon.log.reader`;
- :func:`check_mcap` — an independent CRC-checking validator, in
  :mod:`daemon.log.mcap_check`.
"""

from daemon.log.mcap_check import CheckReport, check_mcap
from daemon.log.reader import LogContents, LogReadError, read_log
from daemon.log.run_log import LogError, LogStats, RunLog

__all__ = [
    "CheckReport",
    "LogContents",
    "LogError",
    "LogReadError",
    "LogStats",
    "RunLog",
    "check_mcap",
    "read_log",
]
