"""Real-time scheduling (subsume.realtime): the setting, and what happens where the OS refuses it."""

from __future__ import annotations

import logging
import os

import pytest

from subsume import realtime
from subsume.errors import ConfigError


@pytest.mark.parametrize(
    ("value", "prio"), [("", 10), ("auto", 10), ("ON", 10), ("off", None), ("0", None), ("1", 1), ("98", 98)]
)
def test_the_setting_reads_auto_off_or_a_priority(value: str, prio: int | None) -> None:
    assert realtime.wanted({realtime.ENV: value}) == prio
    assert realtime.wanted({}) == realtime.DEFAULT_PRIORITY


@pytest.mark.parametrize("value", ["99", "-1", "urgent", "1.5"])
def test_a_bad_setting_is_a_config_error_naming_the_variable(value: str) -> None:
    with pytest.raises(ConfigError, match=f"SUBSUME_REALTIME: {value.lower()!r}: expected auto, off"):
        realtime.wanted({realtime.ENV: value})


def test_refused_realtime_warns_how_to_grant_it_and_runs_on(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    def refuse(*_args: object) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    monkeypatch.delenv(realtime.ENV, raising=False)
    with caplog.at_level(logging.WARNING, logger="subsume"):
        assert realtime.enter("feelforce") == realtime.label()
    (rec,) = caplog.records
    assert "feelforce: cannot run at real-time priority 10 (Operation not permitted)" in rec.getMessage()
    assert "ulimit -r 10" in rec.getMessage() and "SUBSUME_REALTIME=off" in rec.getMessage()


def test_off_does_not_touch_the_scheduler(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(os, "sched_setscheduler", lambda *_: pytest.fail("scheduler changed"))
    monkeypatch.setenv(realtime.ENV, "off")
    assert realtime.enter("feelforce") == realtime.label()


def test_label_names_a_realtime_policy_and_nothing_else() -> None:
    if os.sched_getscheduler(0) == os.SCHED_OTHER:
        assert realtime.label() == ""
    assert realtime.label(2**22 + 12345) == ""  # no such process: nothing to show
