"""The controller's watch on its driver, without ROS: explicit times and stamps."""

from __future__ import annotations

import math

import pytest

from hydro_press_control.loop.watchdogs import (
    MeasurementWatchdog,
    SamplePeriod,
    StampPairing,
    StepTiming,
)

TS = 1e-3
MS = 1_000_000


def test_the_measurement_watchdog_fires_after_its_periods_and_resumes() -> None:
    w = MeasurementWatchdog(TS, 5.0)
    assert w.timeout_s == pytest.approx(5e-3)
    assert w.check(100.0) == (False, False)  # no measurement yet: nothing to watch
    assert w.measurement(10.0) is False
    assert w.check(10.004) == (False, False)
    assert w.check(10.00499) == (False, False)  # within the timeout: still fresh
    assert w.check(10.0051) == (True, True)  # entered once
    assert w.check(10.2) == (True, False)  # held, not entered again
    assert w.safe and w.entries == 1
    assert w.longest_gap_s == pytest.approx(0.2)
    assert w.age_s(10.3) == pytest.approx(0.3)
    assert w.measurement(10.3) is True  # resume from rest
    assert not w.safe
    assert w.longest_gap_s == pytest.approx(0.3)
    assert w.check(10.303) == (False, False)
    assert w.measurement(10.304) is False


def test_a_measurement_watchdog_of_zero_periods_never_fires() -> None:
    w = MeasurementWatchdog(TS, 0.0)
    w.measurement(0.0)
    assert w.check(1e6) == (False, False)
    w.timeout_periods = 2.0  # a parameter change takes effect at once
    assert w.check(1e6) == (True, True)


def test_paired_stamps_are_never_counted() -> None:
    pairing = StampPairing(TS, ("pressure", "actuator_state"))
    for k in range(5):
        # pressure first, then actuator_state, of each sample (and the other order)
        if k % 2:
            assert pairing.observe(k * MS, (k - 1) * MS if k else None) == []
        else:
            assert pairing.observe((k - 1) * MS if k else None, k * MS) == []
        assert pairing.observe(k * MS, k * MS) == []
    assert pairing.total == 0 and pairing.last is None


def test_stamps_of_their_own_per_topic_are_unpaired_with_the_reason() -> None:
    pairing = StampPairing(TS, ("pressure", "actuator_state"))
    found = []
    for k in range(4):
        found += pairing.observe(k * MS, (k - 1) * MS + 20_000 if k else None)
        found += pairing.observe(k * MS, k * MS + 20_000)
    assert pairing.counts == {"pressure": 3, "actuator_state": 3}
    assert found[0].topic == "pressure" and found[0].stamp_ns == 0
    assert "actuator_state stamped +0.020 ms from it" in found[0].reason
    assert "one stamp per sample on both" in found[0].reason


def test_a_lost_message_is_named_as_lost() -> None:
    pairing = StampPairing(TS, ("pressure", "actuator_state"))
    pairing.observe(0, 0)
    pairing.observe(1 * MS, 0)  # actuator_state of 1 ms lost
    (lost,) = pairing.observe(2 * MS, 0)
    assert lost.topic == "pressure" and lost.stamp_ns == MS
    assert "no actuator_state of its stamp (the nearest is -1.000 ms" in lost.reason
    assert "lost or late" in lost.reason
    assert pairing.observe(2 * MS, 2 * MS) == []  # sample 2 complete: nothing more


def test_a_faster_driver_is_refused_and_lifted() -> None:
    period = SamplePeriod(TS, window=10)
    verdicts = [period.stamp(k * MS // 2) for k in range(11)]
    assert verdicts[:10] == [None] * 10
    assert verdicts[10] is True and period.refused and period.refusals == 1
    assert period.median_s == pytest.approx(0.5e-3)
    text = period.describe()
    assert "every 0.5 ms" in text and "Ts is 1 ms" in text and "refused" in text
    start = 20 * MS
    back = [period.stamp(start + k * MS) for k in range(11)]
    assert False in back and back[-1] is None  # lifted once the window shows Ts
    assert not period.refused


def test_a_slower_driver_is_reported_not_refused() -> None:
    period = SamplePeriod(TS, window=10)
    assert [period.stamp(k * 2 * MS) for k in range(30)] == [None] * 30
    assert period.slow and not period.refused
    assert "every 2 ms" in period.describe() and "slower by 2" in period.describe()


def test_an_overloaded_driver_is_not_refused() -> None:
    """Intervals of 1 to 4 Ts (a plant that skips steps), mean 2.5 Ts: reported, not refused."""
    period = SamplePeriod(TS, window=100)
    stamp = 0
    for k in range(300):
        stamp += (1 + k % 4) * MS
        assert period.stamp(stamp) is None
    assert not period.refused and period.slow
    assert period.mean_s == pytest.approx(2.5e-3)


def test_jitter_around_ts_is_accepted() -> None:
    period = SamplePeriod(TS, window=100)
    stamp = 0
    for k in range(300):
        stamp += MS + (300_000 if k % 2 else -300_000)
        period.stamp(stamp)
    assert not period.refused and not period.slow
    period.restart()
    assert period.median_s is None


def test_bad_sample_period_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="window 1 must be >= 2"):
        SamplePeriod(TS, window=1)


def test_step_timing_counts_unanswered_and_late_samples() -> None:
    timing = StepTiming(TS)
    assert math.isnan(timing.latency_s)
    for k in range(10):
        timing.sample(k * MS)
        timing.sample(k * MS)  # the second message of a sample counts once
    for k in range(6):
        timing.answer(k * MS, k * MS + (2 * MS if k == 5 else 200_000))
    assert timing.samples == 10 and timing.answered == 6 and timing.unanswered == 4
    assert timing.late == 1
    assert timing.latency_s == pytest.approx(2e-3)


def test_a_driver_heard_but_never_complete_arms_the_watchdog() -> None:
    w = MeasurementWatchdog(TS, 5.0)
    w.heard(1.0)
    w.heard(1.004)  # only the first message arms it
    assert w.check(1.0049) == (False, False)
    assert w.check(1.0051) == (True, True)
    assert w.longest_gap_s == pytest.approx(5.1e-3)


def test_the_reason_names_the_nearest_partner() -> None:
    """actuator_state 20 us late, overtaken after the next pressure: still 'different stamps'."""
    pairing = StampPairing(TS, ("pressure", "actuator_state"))
    found = pairing.observe(0, 20_000)
    found += pairing.observe(3 * MS, 20_000)  # a late machine: the next pressure 3 ms on
    found += pairing.observe(3 * MS, 3 * MS + 20_000)
    assert [u.topic for u in found] == ["pressure", "actuator_state"]
    for u in found:
        assert "stamped" in u.reason and "different stamps" in u.reason, u.reason
