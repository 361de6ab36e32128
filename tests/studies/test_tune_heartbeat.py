"""The tuning worker's heartbeat (studies.tune.run._Heartbeat): one thread for all trials."""

from __future__ import annotations

import itertools
import threading
import time

from studies.tune.run import _Heartbeat


class _Storage:
    def __init__(self) -> None:
        self.beats: list[tuple[int, float]] = []
        self.lock = threading.Lock()

    def set_trial_user_attr(self, trial_id: int, key: str, value: float) -> None:
        assert key == "heartbeat"
        with self.lock:
            self.beats.append((trial_id, time.monotonic()))


def test_one_thread_beats_each_trial_every_interval_and_never_after_it_ends():
    storage = _Storage()
    every = 0.05
    beat = _Heartbeat(storage, every)
    threads_before = threading.active_count()
    spans = {}
    try:
        for trial_id in (3, 4, 5):
            t0 = time.monotonic()
            with beat.trial(trial_id):
                time.sleep(0.32)
            spans[trial_id] = (t0, time.monotonic())
            n = len(storage.beats)
            time.sleep(2 * every)  # between trials: no beat for anyone
            assert len(storage.beats) == n
        assert threading.active_count() == threads_before + 1  # one thread for all trials
    finally:
        beat.close()
    assert threading.active_count() == threads_before
    for trial_id, (t0, t1) in spans.items():
        times = [t for i, t in storage.beats if i == trial_id]
        assert 2 <= len(times) <= 7, times  # 6 on an idle machine
        assert all(t0 + every <= t <= t1 for t in times)  # the first beat is one interval in
        gaps = [b - a for a, b in itertools.pairwise(times)]
        assert min(gaps) >= every * 0.99
    assert {i for i, _ in storage.beats} == set(spans)


def test_a_refused_beat_does_not_stop_the_heartbeat():
    class Refusing(_Storage):
        def set_trial_user_attr(self, trial_id: int, key: str, value: float) -> None:
            super().set_trial_user_attr(trial_id, key, value)
            raise RuntimeError("trial is finished")

    storage = Refusing()
    beat = _Heartbeat(storage, 0.03)
    try:
        with beat.trial(1):
            time.sleep(0.2)
    finally:
        beat.close()
    assert len(storage.beats) >= 3
