"""The trial protocol of scilc robot-sim and scilc hardware (hardware.protocol):
its messages on the trial channel."""

from drake import lcmt_drake_signal

from scilc_drake.hardware.protocol import parse_trial_message, trial_message


def test_trial_messages_round_trip_and_junk_is_ignored():
    event = parse_trial_message(trial_message("start", 7, 9.5, 123))
    assert (event.event, event.iteration, event.period_s) == ("start", 7, 9.5)
    assert parse_trial_message(b"\x00" * 5) is None
    junk = lcmt_drake_signal()
    junk.dim = 3
    junk.val = [42.0, 1.0, 1.0]  # no such event
    junk.coord = ["a", "b", "c"]
    assert parse_trial_message(junk.encode()) is None
