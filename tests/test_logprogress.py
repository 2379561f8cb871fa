"""Progress in a log (issue 14): plain lines every interval with done/total, rate and ETA; one per stage."""

from __future__ import annotations

import io

from mdarqn_cli.cli.logprogress import LogProgress, duration


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_lines_every_interval_with_rate_and_eta():
    out, clock = io.StringIO(), Clock()
    p = LogProgress(interval=30, out=out, clock=clock)
    with p("day 3 learn", total=800, completed=200) as bar:
        for _ in range(10):  # 10 updates in 20 s: under the interval, nothing yet
            clock.t += 2
            bar.advance()
        assert out.getvalue() == ""
        clock.t += 20  # 40 s after the start, 20 updates since it: 0.5/s; 580 left -> 1160 s
        bar.advance(10)
        assert out.getvalue() == "day 3 learn: 220/800 (28%), 0.5/s, ETA 19m20s\n"
        clock.t += 1
        bar.advance()  # 1 s later: no second line within the interval
    assert out.getvalue().count("\n") == 1
    p.stage_finished(3, "learn", 3725, {})
    p.stage_finished(3, "evaluate", 41, {"accuracy": 0.5125})
    p.stage_finished(0, "testset", 2, {})
    p.stage_finished(1, "collect", 98, {"handshake_success": 42, "handshake_failure": 407,
                                        "hands_in_view": {"steps": 163, "offered": 40, "taken": 37}})
    p.stage_finished(2, "collect", 5, {"handshake_success": 0, "handshake_failure": 3, "hands_in_view": None})
    assert out.getvalue().splitlines()[1:] == ["day 3 learn: done in 1h02m", "day 3 evaluate: done in 41s, "
                                               "accuracy 0.512", "test set: done in 2s",
                                               "day 1 collect: done in 1m38s, 42 of 449 hands taken, a hand in view "
                                               "at 163 steps (37 taken)",
                                               "day 2 collect: done in 5s, 0 of 3 hands taken"]


def test_duration():
    assert (duration(0), duration(59.4), duration(61), duration(7200)) == ("0s", "59s", "1m01s", "2h00m")
