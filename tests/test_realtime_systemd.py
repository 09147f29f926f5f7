"""The systemd unit and the rig install files: the essentials, and systemd's own checks
where its tools are installed."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

SYSTEMD = Path(__file__).resolve().parents[1] / "systemd"
UNIT = SYSTEMD / "sliderctl@.service"


def parse_unit(text: str) -> dict[str, dict[str, list[str]]]:
    """systemd's INI dialect: sections, repeatable keys, '#'/';' comments, '\\' joins."""
    sections: dict[str, dict[str, list[str]]] = {}
    current = None
    lines = iter(text.splitlines())
    for line in lines:
        while line.endswith("\\"):
            line = line[:-1] + " " + next(lines, "")
        line = line.strip()
        if not line or line[0] in "#;":
            continue
        if line.startswith("["):
            assert line.endswith("]"), line
            current = sections.setdefault(line[1:-1], {})
            continue
        assert current is not None, f"key outside a section: {line}"
        key, sep, value = line.partition("=")
        assert sep, f"not a key=value line: {line}"
        current.setdefault(key.strip(), []).append(value.strip())
    return sections


@pytest.fixture(scope="module")
def unit() -> dict[str, dict[str, list[str]]]:
    return parse_unit(UNIT.read_text())


def one(unit, section: str, key: str) -> str:
    values = unit[section].get(key)
    assert values is not None, f"[{section}] {key}= missing"
    assert len(values) == 1, f"[{section}] {key}= set {len(values)} times"
    return values[0]


def test_the_unit_has_the_essentials(unit) -> None:
    assert one(unit, "Service", "Type") == "notify"
    assert one(unit, "Service", "NotifyAccess") == "main"
    assert re.fullmatch(r"\d+(ms|s|min)?", one(unit, "Service", "WatchdogSec"))
    assert one(unit, "Service", "Restart") == "no"
    assert one(unit, "Service", "LimitMEMLOCK") == "infinity"
    assert 1 <= int(one(unit, "Service", "LimitRTPRIO")) <= 99
    assert one(unit, "Service", "KillSignal") == "SIGTERM"
    assert one(unit, "Service", "TimeoutStopSec")
    exec_start = one(unit, "Service", "ExecStart").split()
    assert exec_start[0].endswith("/sliderctl") and exec_start[1] == "run"
    assert exec_start[2] == "/etc/sliderctl/%i.yaml"  # the instance names the experiment
    assert set(one(unit, "Service", "SuccessExitStatus").split()) == {"130", "143"}


def test_the_unit_leaves_real_time_to_the_daemon(unit) -> None:
    for key in ("CPUSchedulingPolicy", "CPUSchedulingPriority", "CPUAffinity"):
        assert key not in unit["Service"]
    assert unit["Service"].get("RestrictRealtime", ["no"]) == ["no"]
    assert "Install" not in unit  # never started at boot by accident


def _verify_copy(tmp_path: Path) -> Path:
    """The unit as an instance, with ExecStart's program pointed at an existing file:
    verify checks the binary exists, and sliderctl is not installed system-wide here."""
    text = UNIT.read_text()
    program = one(parse_unit(text), "Service", "ExecStart").split()[0]
    copy = tmp_path / "sliderctl@whitworth_pp.service"
    copy.write_text(text.replace(program, sys.executable))
    return copy


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_verify_accepts_the_unit(tmp_path: Path) -> None:
    copy = _verify_copy(tmp_path)
    out = subprocess.run(["systemd-analyze", "verify", str(copy)], capture_output=True,
                         text=True, timeout=60)
    # verify exits 0 even for unknown keys; its complaints name the file
    complaints = [ln for ln in (out.stdout + out.stderr).splitlines() if copy.name in ln]
    assert out.returncode == 0 and not complaints, out.stdout + out.stderr


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_verify_would_catch_a_typo(tmp_path: Path) -> None:
    """The check above can fail: a misspelt key is reported."""
    copy = _verify_copy(tmp_path)
    copy.write_text(copy.read_text().replace("WatchdogSec=", "WatchdogSecs="))
    out = subprocess.run(["systemd-analyze", "verify", str(copy)], capture_output=True,
                         text=True, timeout=60)
    assert "WatchdogSecs" in out.stdout + out.stderr


def test_udev_rule_gives_the_group_access_to_the_s626_nodes() -> None:
    rules = [ln for ln in (SYSTEMD / "60-sliderctl-s626.rules").read_text().splitlines()
             if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(rules) == 1
    pairs = {key + op: value for key, op, value in re.findall(r'(\w+)(==|=)"([^"]*)"', rules[0])}
    assert pairs == {"KERNEL==": "s626a[0-9]*", "GROUP=": "sliderctl", "MODE=": "0660"}


def test_limits_file_grants_rtprio_and_memlock_to_the_group() -> None:
    entries = {}
    for ln in (SYSTEMD / "sliderctl-limits.conf").read_text().splitlines():
        if ln.strip() and not ln.lstrip().startswith("#"):
            domain, kind, item, value = ln.split()
            assert domain == "@sliderctl" and kind in ("-", "soft", "hard")
            entries[item] = value
    unit_rtprio = one(parse_unit(UNIT.read_text()), "Service", "LimitRTPRIO")
    assert entries == {"rtprio": unit_rtprio, "memlock": "unlimited"}


@pytest.mark.skipif(shutil.which("systemd-sysusers") is None, reason="no systemd-sysusers")
def test_sysusers_creates_the_service_user_and_group(tmp_path: Path) -> None:
    (tmp_path / "etc").mkdir()
    out = subprocess.run(["systemd-sysusers", f"--root={tmp_path}",
                          str(SYSTEMD / "sliderctl.sysusers")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    passwd = (tmp_path / "etc" / "passwd").read_text()
    group = (tmp_path / "etc" / "group").read_text()
    assert re.search(r"^sliderctl:x:\d+:\d+:.*:/var/lib/sliderctl:", passwd, re.M)
    assert re.search(r"^sliderctl:x:\d+:", group, re.M)
    unit = parse_unit(UNIT.read_text())
    assert one(unit, "Service", "User") == one(unit, "Service", "Group") == "sliderctl"
