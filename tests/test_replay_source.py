"""Bad input to replay: each a clear message, a distinct exit code, never a traceback;
a truncated file is read up to its last complete chunk and says so."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from mcap.exceptions import McapError
from mcap.records import Message
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from daemon.cli import main
from daemon.log.record import LOG_FORMAT_VERSION, METADATA_NAME
from daemon.replay import (
    EXIT_NEWER_FORMAT,
    EXIT_NO_TICK_TOPIC,
    EXIT_NOT_MCAP,
    EXIT_USAGE,
)
from daemon.replay.source import TRUNCATED_EXIT_REASON, ReplayError, open_log
from daemon.replay.synthetic import synthetic_metadata, synthetic_ticks, write_log

N = 5000
PER_CHUNK = 1000

@pytest.fixture(autouse=True)
def _keep_structlog_global(monkeypatch):
    """main() configures structlog on the stderr it sees — this test's captured one,
    closed after it — and later tests' loggers would write there: skip that set-up."""
    monkeypatch.setattr("daemon.logsetup.configure", lambda **_: None)



@pytest.fixture(scope="module")
def ticks() -> np.ndarray:
    return synthetic_ticks(N)


@pytest.fixture
def complete_log(tmp_path, ticks):
    path = tmp_path / "run.mcap"
    write_log(path, ticks, metadata=synthetic_metadata(ticks), period_ns=1_000_000,
              ticks_per_flush=PER_CHUNK)
    return path


def _replay(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(["replay", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def _assert_clean_error(err: str) -> None:
    assert "Traceback" not in err
    assert err.startswith("sliderctl replay: ")
    assert len(err.strip().splitlines()) == 1


def test_not_mcap_file(tmp_path, capsys):
    path = tmp_path / "notes.mcap"
    path.write_text("experiment: not a log\n")
    code, out, err = _replay(capsys, str(path))
    assert code == EXIT_NOT_MCAP
    _assert_clean_error(err)
    assert "not an MCAP file" in err and str(path) in err
    assert out == ""


def test_empty_file_is_not_mcap(tmp_path, capsys):
    path = tmp_path / "empty.mcap"
    path.write_bytes(b"")
    code, _, err = _replay(capsys, str(path))
    assert code == EXIT_NOT_MCAP
    _assert_clean_error(err)


def test_missing_file_is_a_usage_error(tmp_path, capsys):
    code, _, err = _replay(capsys, str(tmp_path / "nope.mcap"))
    assert code == EXIT_USAGE
    _assert_clean_error(err)
    assert "no such file" in err


def test_newer_format_version(tmp_path, ticks, capsys, monkeypatch):
    monkeypatch.setattr("daemon.log.log_file.LOG_FORMAT_VERSION", LOG_FORMAT_VERSION + 1)
    path = tmp_path / "future.mcap"
    write_log(path, ticks[:100], metadata=synthetic_metadata(ticks[:100]), period_ns=1_000_000)
    code, _, err = _replay(capsys, str(path))
    assert code == EXIT_NEWER_FORMAT
    _assert_clean_error(err)
    assert f"log_format_version {LOG_FORMAT_VERSION + 1}" in err


def test_log_without_tick_topic(tmp_path, capsys):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        schema = w.register_schema("Note", "jsonschema", b"{}")
        channel = w.register_channel("/other/topic", "json", schema)
        for i in range(10):
            w.add_message(channel, i, json.dumps({"i": i}).encode(), i)
        w.add_metadata(METADATA_NAME, {"log_format_version": str(LOG_FORMAT_VERSION)})
        w.finish()
    code, _, err = _replay(capsys, str(path))
    assert code == EXIT_NO_TICK_TOPIC
    _assert_clean_error(err)
    assert "/sliderctl/tick" in err


def test_exit_codes_are_distinct():
    codes = {EXIT_USAGE, EXIT_NOT_MCAP, EXIT_NEWER_FORMAT, EXIT_NO_TICK_TOPIC}
    assert len(codes) == 4 and 0 not in codes and 1 not in codes


def test_killed_logger_file_reads_every_flushed_tick(tmp_path, ticks, capsys):
    path = tmp_path / "killed.mcap"
    write_log(path, ticks, metadata=synthetic_metadata(ticks), period_ns=1_000_000,
              ticks_per_flush=PER_CHUNK, finish=False)
    log = open_log(path)
    assert not log.complete
    assert log.ticks.tobytes() == ticks.tobytes()  # every flush closed a chunk
    code, out, err = _replay(capsys, str(path), "--json")
    assert code == 0
    assert "Traceback" not in err and "truncated file" in err and "5 000 ticks" in err
    summary = json.loads(out)
    assert summary["log_complete"] is False and "truncated" in summary["log_note"]
    assert summary["ticks"] == N
    assert summary["exit_reason"] == TRUNCATED_EXIT_REASON and summary["exit_code"] is None


def _messages_before_cut(data: bytes) -> int:
    """Independent count: mcap's own stream reader over the cut bytes yields the
    messages of every complete chunk, then raises at the cut."""
    n = 0
    try:
        for record in StreamReader(io.BytesIO(data)).records:
            if isinstance(record, Message):
                n += 1
    except McapError:
        pass
    return n


@pytest.mark.parametrize("fraction", [0.3, 0.55, 0.8])
def test_power_cut_mid_file_counts_complete_chunks(tmp_path, complete_log, ticks, fraction):
    """Cut the file anywhere: replay reads the chunks that end before the cut — the
    count mcap's own chunk index predicts — and reports their count and time range."""
    data = complete_log.read_bytes()
    cut = int(len(data) * fraction)
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:cut])
    expected = _messages_before_cut(data[:cut])
    log = open_log(path)
    assert not log.complete
    assert log.n_ticks == expected
    assert 0 < expected < N and expected % PER_CHUNK == 0
    assert log.ticks.tobytes() == ticks[:expected].tobytes()  # bit for bit (q is NaN)
    last_t = ticks["t"][expected - 1]
    assert f"{expected:,}".replace(",", " ") + " ticks" in log.note
    assert f"{last_t:.3f} s" in log.note


def test_stored_facts_come_back_with_the_replayed_path(tmp_path, ticks):
    facts = {"experiment": "synthetic_sine", "controller": "pole_placement",
             "exit_reason": "completed", "exit_code": 0, "log_path": "/elsewhere/run.mcap",
             "period_s": 0.001, "reference_period_s": 2.0, "duration_s": 5.001,
             "dropped_log_records": 3, "dropped_log_events": 0, "log_failure": "",
             "faults": [], "realtime": [], "gc_collections": 0, "state": "stopped"}
    path = tmp_path / "with_facts.mcap"
    write_log(path, ticks, metadata=synthetic_metadata(ticks), period_ns=1_000_000,
              end_record={"facts": json.dumps(facts)})
    log = open_log(path)
    got = log.facts()
    assert got.exit_reason == "completed" and got.dropped_log_records == 3
    assert got.log_path == str(path)


def test_facts_without_summary_record_come_from_the_experiment_yaml(complete_log):
    log = open_log(complete_log)
    facts = log.facts()
    assert facts.controller == "pole_placement"
    assert facts.reference_period_s == 2.0      # sine at 0.5 Hz in the YAML
    assert facts.period_s == 0.001
    assert facts.duration_s == pytest.approx(5.001)


def test_magic_only_file_has_nothing_to_replay(tmp_path):
    path = tmp_path / "x.mcap"
    path.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 3)
    with pytest.raises(ReplayError) as info:
        open_log(path)
    assert info.value.exit_code == EXIT_NO_TICK_TOPIC
    assert "no /sliderctl/tick records" in str(info.value)
