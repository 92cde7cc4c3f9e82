"""The player's frame logic on a fake clock: the real DynamixelBus and dynamixel-sdk on
the virtual bus's SimServer in this process (no pseudo-terminal, no sleeping), so every
time below is exact: frames land when they are due, to the microsecond of fake time.
"""

from __future__ import annotations

import numpy as np
import pytest

from playhelp import IDS, REST, find_block, sim_rig, write_show


def show_part(rig, res, since=0):
    """Arrival times and goals of the show's own frames (after the ease-in)."""
    t, goals = rig.arrived(since)
    i0 = res.sends_before_show
    n = res.frames_sent
    return t[i0 : i0 + n], goals[i0 : i0 + n], t, goals


def test_every_frame_lands_when_due_then_the_servos_ease_to_rest(tmp_path):
    rig = sim_rig(write_show(tmp_path, 1.2, audio=False))
    before = rig.server.count()
    res = rig.player().run()
    fr = rig.frames
    assert res.fault is None and not res.stopped and res.rested
    assert (res.frames_sent, res.frames_total, res.late, res.skipped) == (121, 121, 0, 0)
    t, goals, t_all, all_goals = show_part(rig, res, before)
    assert np.array_equal(goals, fr.values)  # every frame, in order, with the rendered ticks
    due = res.t_ref + fr.t  # lead 0: frame k is due at its show time
    assert np.allclose(t, due, atol=1e-9)  # sent when due: never early, not late
    assert res.offset_ms["max"] == pytest.approx(0.0, abs=1e-6)
    assert res.jitter_ms["max"] == pytest.approx(0.0, abs=1e-6)
    # Before: an ease from the rest pose; after: an ease back that ends exactly at rest.
    assert res.sends_before_show >= 30 and np.array_equal(all_goals[-1], REST)
    assert len(all_goals) > res.sends_before_show + 121 + 20
    assert rig.bus.errors and all(e.total == 0 for e in rig.bus.errors.values())
    assert "frames sent: 121 of 121, late: 0" in res.report_lines(rig.bus)[0]


def test_lead_sends_every_frame_that_much_earlier(tmp_path):
    rig = sim_rig(write_show(tmp_path, 0.5, audio=False))
    res = rig.player(lead=0.08).run()
    t, goals, _, _ = show_part(rig, res)
    fr = rig.frames
    assert res.frames_sent == len(fr.t)
    assert np.allclose(t - (res.t_ref + fr.t), -0.08, atol=1e-9)


def test_start_and_end_play_only_that_span(tmp_path):
    rig = sim_rig(write_show(tmp_path, 1.2, audio=False))
    res = rig.player(end=0.9).run(at=0.5)
    assert (res.frames_sent, res.frames_total) == (41, 41)
    _, goals, _, all_goals = show_part(rig, res)
    assert np.array_equal(goals, rig.frames.values[50:91])
    # Nothing of the show outside the span was sent (ease frames lie between poses).
    assert find_block(all_goals, rig.frames.values[49:51]) == -1
    assert find_block(all_goals, rig.frames.values[90:92]) == -1


def test_a_stalled_thread_skips_the_frames_it_missed_instead_of_bursting(tmp_path):
    rig = sim_rig(write_show(tmp_path, 1.0, audio=False))
    player = rig.player(monitor_hz=0)
    # 0.4 s into the show the sending thread is held up for 35 ms (the OS ran something else).
    def stall():
        rig.timer.advance(0.035)

    def arm():  # once the show's clock runs, schedule the stall at show time 0.405
        if player.result.t_ref:
            rig.timer.at(player.result.t_ref + 0.405, stall)
        else:
            rig.timer.after(0.001, arm)

    rig.timer.after(0.001, arm)
    res = player.run()
    k, due, sent = res.log.view()
    fr = rig.frames
    assert res.frames_sent + res.skipped == res.frames_total == len(fr.t)
    # Woken at 0.440 s: frames 41..43 are more than a period behind and are dropped;
    # frame 44 is due right then and goes out on time.
    assert res.skipped == 3 and res.late == 0
    gap = np.flatnonzero(np.diff(k) > 1)
    assert len(gap) == 1 and k[gap[0]] == 40 and k[gap[0] + 1] == 44
    # No burst: consecutive sends stay at least most of a period apart.
    assert np.diff(sent).min() >= 0.5 / fr.rate - 1e-9
    # Every frame is sent at or after its due time, never early.
    assert np.all(sent >= due - 1e-9)


def at_show_time(rig, player, t_show, fn):
    """Run ``fn`` when the player's clock reaches show time ``t_show`` (fake time)."""

    def arm():
        due = player.transport.when(t_show)
        if due is not None:
            rig.timer.at(due, fn)
        else:
            rig.timer.after(0.001, arm)

    rig.timer.after(0.001, arm)


def test_a_frame_a_little_late_is_sent_late_and_counted(tmp_path):
    rig = sim_rig(write_show(tmp_path, 0.6, audio=False))
    player = rig.player(monitor_hz=0)
    at_show_time(rig, player, 0.205, lambda: rig.timer.advance(0.012))  # wakes at 0.217
    res = player.run()
    k, due, sent = res.log.view()
    assert res.skipped == 0 and res.late == 1 and res.frames_sent == len(rig.frames.t)
    i = int(np.argmax(sent - due))
    assert k[i] == 21 and (sent - due)[i] == pytest.approx(0.007, abs=1e-9)
    assert "late: 1" in res.report_lines()[0]


@pytest.mark.parametrize("abort", [False, True])
def test_stop_mid_show_goes_to_rest(tmp_path, abort):
    rig = sim_rig(write_show(tmp_path, 3.0, audio=False))
    player = rig.player()
    at_show_time(rig, player, 1.0, lambda: player.stop(abort=abort))
    res = player.run()
    assert res.stopped and res.rested and res.fault is None
    assert res.frames_sent == 101  # frames 0..100: the stop came at 1.0 s, right after frame 100
    _, goals = rig.arrived()
    assert np.array_equal(goals[-1], REST)
    after = len(goals) - (res.sends_before_show + res.frames_sent)
    if abort:
        assert after == 1  # straight to rest, no easing
    else:
        assert after >= 30  # an ease of ≥ 0.3 s at 100 Hz
        steps = np.abs(np.diff(goals[-after - 1 :], axis=0)).max(axis=0)
        assert np.all(steps <= 0.5 * rig.frames.speeds / rig.frames.rate * 1.5 + 1)


def test_rest_at_end_false_holds_the_pose_on_stop(tmp_path):
    rig = sim_rig(write_show(tmp_path, 3.0, audio=False))
    player = rig.player(rest_at_end=False)
    at_show_time(rig, player, 1.3, player.stop)
    res = player.run(at=0.5)
    assert res.stopped and not res.rested and res.fault is None
    _, goals = rig.arrived()
    k, _, _ = res.log.view()
    assert k[0] == 50 and k[-1] == 130
    assert np.array_equal(goals[-1], rig.frames.values[130])  # holds the last frame sent


def test_a_servo_removed_mid_show_is_reported_once_and_the_others_go_on(tmp_path):
    rig = sim_rig(write_show(tmp_path, 1.5, audio=False))
    player = rig.player()
    at_show_time(rig, player, 0.8, lambda: setattr(rig.server.servos[5], "online", False))
    res = player.run()
    assert res.fault is None
    assert res.events == ["servo 5 (string e) stopped answering; the show goes on without its read-back"]
    e5 = res.errors[5]
    # Polled at 10 Hz, after frames 89, 99, 109: three misses in a row make the verdict.
    assert e5.timeouts == 3 and e5.missing_since == pytest.approx(res.t_ref + 1.09, abs=1e-6)
    assert all(res.errors[i].total == 0 for i in IDS if i != 5)
    assert res.frames_sent == len(rig.frames.t) and res.late == 0  # the read-backs never made a frame late
    t, goals, _, _ = show_part(rig, res)
    assert np.array_equal(goals, rig.frames.values)  # the others got every frame (5 is offline: its goal is
    assert "errors: servo 5 (string e): 3 timeouts" in "\n".join(res.report_lines(rig.bus))


def test_corrupt_status_packets_are_counted_not_fatal(tmp_path):
    rig = sim_rig(write_show(tmp_path, 1.0, audio=False))
    rig.server.corrupt_every = 4
    res = rig.player().run()
    assert res.fault is None and res.frames_sent == len(rig.frames.t)
    assert rig.bus.corrupt_packets > 0
    assert sum(e.corrupt for e in res.errors.values()) == rig.bus.corrupt_packets
    assert res.events == []  # a corrupt reply is still an answer


def test_ease_in_from_a_far_pose_respects_half_the_speed_limit(tmp_path):
    far = {i: int(REST[i - 1]) + 600 for i in IDS}
    rig = sim_rig(write_show(tmp_path, 0.5, audio=False), positions=far)
    res = rig.player().run()
    _, goals = rig.arrived()
    fr = rig.frames
    ease = goals[: res.sends_before_show]
    start = np.array([far[i] for i in IDS])
    assert len(ease) >= 2
    assert np.abs(ease[0] - start).max() < 60  # starts near where they were
    assert np.array_equal(ease[-1], fr.values[0])  # ends on the first frame
    step = np.abs(np.diff(np.vstack([start, ease]), axis=0)).max(axis=0)
    assert np.all(step <= 0.5 * fr.speeds / fr.rate * 1.5 + 1)  # smoothstep peaks at 1.5 × the mean speed
    # 600 ticks at half the limit take longer than the minimum ease of 0.3 s.
    assert res.sends_before_show > 30


def test_a_servo_missing_at_start_is_left_out_of_every_frame(tmp_path):
    rig = sim_rig(write_show(tmp_path, 0.4, audio=False), ids=IDS[:-1])
    assert rig.missing == [9]
    res = rig.player().run()
    assert res.fault is None and res.frames_sent == len(rig.frames.t)
    _, goals = rig.arrived()
    assert np.all(goals[:, 8] == -1) and np.all(goals[:, :8] >= 0)


class FakeAudio:
    """An audio device on the fake clock: it asks for a 10-ms period of samples on a
    crystal that runs ``ppm`` slow, its callbacks late by up to ``jitter`` s (every fifth
    on time), feeding the real :class:`AudioClock` exactly as the miniaudio thread does."""

    def __init__(self, timer, *, ppm: float = 0.0, jitter: float = 0.003, latency: float = 0.02, seed: int = 1):
        from animatronic.playback.clock import AudioClock

        self.timer = timer
        self.sr = 48_000
        self.clock = AudioClock(self.sr, latency, warmup=1)
        self.ppm = ppm
        self.jitter = jitter
        self.rng = np.random.default_rng(seed)
        self.running = False
        self.origin = 0.0

    def start(self, at: float = 0.0, *, preroll: float = 0.0) -> None:
        self.origin = at - preroll
        self.clock.start(self.origin)
        self.t0 = self.timer.now()
        self.running = True
        self._callback(0)

    def _callback(self, n: int) -> None:
        if not self.running:
            return
        ideal = self.t0 + n * 0.010 * (1 + self.ppm * 1e-6)  # when this period is really asked for
        self.clock.callback(n * 480, max(self.timer.now(), ideal))
        nxt = ideal + 0.010 * (1 + self.ppm * 1e-6)
        late = 0.0 if (n + 1) % 5 == 0 else float(self.rng.uniform(0, self.jitter))
        self.timer.at(nxt + late, lambda: self._callback(n + 1))

    def heard(self, t: np.ndarray) -> np.ndarray:
        """The true moment show time ``t`` is heard (what the estimate should find)."""
        return self.t0 + (t - self.origin) * (1 + self.ppm * 1e-6) + self.clock.latency

    def stop(self) -> None:
        self.running = False
        self.clock.stop()

    def when(self, t: float):
        return self.clock.when(t)

    def position(self, now=None) -> float:
        p = self.clock.position(now)
        return self.origin if p is None else p


@pytest.mark.parametrize("ppm", [0.0, -150.0, 150.0])
def test_frames_follow_the_audio_clock_not_the_system_clock(tmp_path, ppm):
    rig = sim_rig(write_show(tmp_path, 10.0, audio=False))
    audio = FakeAudio(rig.timer, ppm=ppm)
    res = rig.player(audio, monitor_hz=0).run()
    k, due, sent = res.log.view()
    assert res.frames_sent == len(rig.frames.t) and res.skipped == 0
    err = sent - audio.heard(rig.frames.t[k])
    # Late callbacks never pull the clock: frames go out when their sound is heard, never
    # early (by more than what a device 150 ppm off gains on the clock between callbacks).
    assert err.min() >= -2e-5
    assert np.percentile(err, 99) < 0.0005 and err.max() < 0.002
    # Over 10 s a device 150 ppm off drifts 1.5 ms from the system clock: the frames follow it.
    wall = sent - (res.t_ref + rig.frames.t[k])
    assert wall[-1] - wall[0] == pytest.approx(10.0 * ppm * 1e-6, abs=0.0003)
