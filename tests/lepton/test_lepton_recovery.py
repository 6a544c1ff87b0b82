"""The recovery ladder: escalation order, doubling back-off with a cap, reset on a good frame, lost."""

from __future__ import annotations

from gateway.lepton.recovery import RecoveryLadder, Step


def run_until_lost(ladder: RecoveryLadder, start: float = 0.0, step_s: float = 0.25):
    attempts, now = [], start
    while not ladder.lost:
        a = ladder.due(now)
        if a:
            attempts.append(a)
        now += step_s
    return attempts


def test_nothing_is_due_before_reopen_after_s():
    ladder = RecoveryLadder(2.0, 30.0)
    ladder.start(100.0)
    assert ladder.due(101.9) is None
    assert ladder.due(102.0).step is Step.REOPEN


def test_steps_escalate_reopen_reset_rediscover_then_lost():
    ladder = RecoveryLadder(1.0, 30.0)
    ladder.start(0.0)
    steps = [a.step for a in run_until_lost(ladder)]
    assert steps == [Step.REOPEN, Step.USB_RESET, Step.REDISCOVER, Step.REDISCOVER, Step.REDISCOVER, Step.LOST]


def test_back_off_doubles_and_is_capped():
    ladder = RecoveryLadder(2.0, 10.0)
    ladder.start(0.0)
    waits = [round(a.waited_s, 2) for a in run_until_lost(ladder)]
    assert waits == [2.0, 4.0, 8.0, 10.0, 10.0, 10.0]


def test_a_good_frame_resets_the_ladder_and_names_what_fixed_it():
    ladder = RecoveryLadder(1.0, 30.0)
    ladder.start(0.0)
    ladder.due(1.0)
    second = ladder.due(3.0)
    assert second.step is Step.USB_RESET and ladder.active
    fixed = ladder.frame_ok(3.5)
    assert fixed is second and not ladder.active
    assert ladder.due(4.0) is None
    ladder.frame_ok(100.0)  # after a healthy stretch, a new stall starts from the bottom again
    assert ladder.due(101.0).step is Step.REOPEN


def test_healthy_frames_never_trigger_a_step():
    ladder = RecoveryLadder(1.0, 30.0)
    ladder.start(0.0)
    for i in range(100):
        ladder.frame_ok(i * 0.115)
        assert ladder.due(i * 0.115 + 0.1) is None


def test_with_the_profile_defaults_the_camera_is_lost_about_90_s_after_the_last_frame():
    from gateway.sources.purethermal import PureThermalConfig

    c = PureThermalConfig()
    ladder = RecoveryLadder(c.reopen_after_s, c.max_backoff_s)
    ladder.start(0.0)
    attempts = run_until_lost(ladder, step_s=0.5)
    assert [a.waited_s for a in attempts] == [2.0, 4.0, 8.0, 16.0, 30.0, 30.0]  # as docs/hardware.md says
    assert attempts[-1].at == 90.0


def test_once_lost_a_rediscovery_is_offered_every_max_backoff_s():
    ladder = RecoveryLadder(1.0, 5.0)
    ladder.start(0.0)
    run_until_lost(ladder)
    lost_at = ladder.last_attempt.at
    assert ladder.due(lost_at + 4.9) is None
    again = ladder.due(lost_at + 5.0)
    assert again.step is Step.REDISCOVER and ladder.lost
    assert ladder.frame_ok(lost_at + 5.5) is again and not ladder.lost and not ladder.active


def test_a_stall_soon_after_a_recovery_waits_longer_before_reopening():
    ladder = RecoveryLadder(2.0, 30.0)
    ladder.start(0.0)
    assert ladder.due(2.0).waited_s == 2.0
    ladder.frame_ok(2.1)  # recovered
    ladder.frame_ok(5.0)  # ...and stalled again 3 s later, well within max_backoff_s
    assert ladder.due(7.0) is None
    assert ladder.due(9.0).waited_s == 4.0  # the flapping stream is not reopened every 2 s
    ladder.frame_ok(9.1)
    ladder.frame_ok(12.0)  # and again
    assert ladder.due(19.9) is None
    assert ladder.due(20.0).waited_s == 8.0
    ladder.frame_ok(20.1)
    ladder.frame_ok(200.0)  # healthy for longer than max_backoff_s: back to the first rung
    assert ladder.due(202.0).waited_s == 2.0
