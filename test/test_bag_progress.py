"""The bookkeeping of lossless recording (bag.progress): no ROS."""

from __future__ import annotations

import pytest

from hydro_press_control.bag import progress
from hydro_press_control.bag.cdr import CdrError, encode_fluid_pressure


def test_sequence_gaps_count_the_skipped_numbers_per_publisher() -> None:
    gaps = progress.SequenceGaps()
    assert [gaps.take(s) for s in (1, 2, 3, 5, 6)] == [0, 0, 0, 1, 0]
    # a second publisher starts at 1: a new stream, not a loss
    assert [gaps.take(s) for s in (1, 2)] == [0, 0]
    assert gaps.take(10) == 3  # the first stream skipped 7, 8, 9
    assert gaps.take(3) == 0  # the second goes on
    assert gaps.lost == 4 and gaps.received == 9 and not gaps.unsupported


def test_sequence_numbers_the_middleware_lacks_are_no_loss() -> None:
    gaps = progress.SequenceGaps()
    assert gaps.take(0) == 0 and gaps.take(0) == 0
    assert gaps.unsupported and gaps.lost == 0


def test_progress_is_the_slowest_written_topic() -> None:
    written = progress.WrittenSteps()
    assert written.progress(["/pressure", "/actuator_command"]) == -1
    written.wrote("/pressure", 5_000_000)
    # a topic not written yet (its publisher has not published) holds nothing back
    assert written.progress(["/pressure", "/actuator_command"]) == 5_000_000
    written.wrote("/actuator_command", 3_000_000)
    written.wrote("/actuator_command", 2_000_000)  # a repetition of an older step
    assert written.progress(["/pressure", "/actuator_command"]) == 3_000_000


@pytest.mark.parametrize(
    ("step", "acknowledged_step", "allowed"),
    [(39, None, True), (40, None, False), (40, 0, True), (100, 59, False), (100, 60, True)],
)
def test_the_plant_runs_at_most_lead_steps_ahead(step, acknowledged_step, allowed) -> None:
    acknowledged = -1 if acknowledged_step is None else acknowledged_step * 1_000_000
    assert progress.may_publish(step, acknowledged, 40, 1e-3) is allowed


def test_progress_messages_round_trip() -> None:
    for stamp in (-1, 0, 2_500_000):
        sent = progress.Progress(stamp, "/press1/bag_recorder", 1234, 5)
        assert progress.decode_progress(progress.encode_progress(sent)) == sent
    with pytest.raises(CdrError):
        progress.decode_progress(encode_fluid_pressure(0, 1.0))


def test_header_stamps_and_loss_reports() -> None:
    assert progress.header_stamp_ns(encode_fluid_pressure(1_234_567_890_123, 1.0)) == (
        1_234_567_890_123
    )
    assert progress.header_stamp_ns(b"\x00\x01") is None
    assert progress.parse_loss_report("{/pressure: 3}") == {"/pressure": 3}
    assert progress.parse_loss_report("{}") == {}
    assert progress.parse_loss_report(None) is None
    assert progress.parse_loss_report("[1, 2]") is None
