"""Replay and analysis of run logs (MCAP): summary, plots, CSV, re-runs, compare, and a
driver that plays a log back into the live loop.

Modules, one concept each:

- :mod:`~daemon.replay.source` — open a log, classify bad input, recover the run's facts
- :mod:`~daemon.replay.report` — the replay summary (the same code as ``sliderctl run``)
- :mod:`~daemon.replay.csv_export` — every tick field as a CSV column, exact round trip
- :mod:`~daemon.replay.plots` — the 5-panel PNG, min/max envelope decimation
- :mod:`~daemon.replay.rerun` — run a control chain open loop on the logged measurements
- :mod:`~daemon.replay.verify` — ``--verify``: bit-for-bit reproduction of a logged run
- :mod:`~daemon.replay.counterfactual` — ``--controller``: what another config would do
- :mod:`~daemon.replay.compare` — ``sliderctl compare``: one row per log
- :mod:`~daemon.replay.driver` — ``driver: {type: replay, log: PATH}``
- :mod:`~daemon.replay.synthetic` — logs in the run-log format, for tests and benchmarks
- :mod:`~daemon.replay.cli` — ``replay_main`` / ``compare_main``

Exit codes of ``sliderctl replay`` and ``sliderctl compare`` (docs/replay.md):

== =========================================================================
0  ok (a truncated log is not an error: what is there is read, and said so)
1  ``--verify`` found a difference (the first differing tick is printed)
2  usage or config error (e.g. ``--controller`` config invalid, no such file)
5  not an MCAP file
6  a log from a newer format version than this sliderctl reads
7  an MCAP file without the ``/sliderctl/tick`` topic
== =========================================================================
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_VERIFY_DIFFERS = 1
EXIT_USAGE = 2
EXIT_NOT_MCAP = 5
EXIT_NEWER_FORMAT = 6
EXIT_NO_TICK_TOPIC = 7
