"""Long work with the GIL released: other Python threads run meanwhile, a CancelToken set from
another thread and Ctrl-C (KeyboardInterrupt) stop it, and threads sharing an Analysis take turns."""
import _thread
import threading

import numpy as np
import pytest

import lhvis

# Options that make the LH trace of a small phantom take a second or more on two cores: a tiny
# step and no stopping criterion but the path length.
SLOW = dict(step=0.01, monotonic_threshold=0, gradient_threshold=0, no_rise_criterion=True, max_length=64)
# The same for render, whose step is the sample distance and lh_step the trace's.
SLOW_RENDER = {**{k: v for k, v in SLOW.items() if k != "step"}, "lh_step": SLOW["step"]}


@pytest.fixture(scope="module")
def slow_volume():
    return lhvis.phantom("nested", size=64)


def test_a_cancel_token_set_from_another_thread_stops_the_analysis(slow_volume):
    token = lhvis.CancelToken()
    seen = []
    timer = threading.Timer(0.2, token.cancel)
    timer.start()
    try:
        with pytest.raises(lhvis.CancelledError):
            lhvis.analyze(slow_volume, cancel=token, progress=lambda s, d, t: seen.append((s, d, t)), **SLOW)
    finally:
        timer.cancel()
    assert token.cancelled
    # It stopped inside the trace: the lh stage never reached its total.
    assert not any(s == "lh" and d == t for s, d, t in seen)
    # A fresh analysis of the same volume runs to the end.
    assert lhvis.analyze(slow_volume).histogram.sum() == 64 ** 3


def test_keyboard_interrupt_cancels_the_analysis(slow_volume):
    timer = threading.Timer(0.2, _thread.interrupt_main)  # as Ctrl-C: Python's SIGINT handler raises
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            lhvis.analyze(slow_volume, **SLOW)
    finally:
        timer.cancel()
    timer = threading.Timer(0.2, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            lhvis.render(slow_volume, "auto", width=32, height=32, **SLOW_RENDER)
    finally:
        timer.cancel()


def test_other_threads_run_while_the_analysis_does(slow_volume):
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(1)
            stop.wait(0.005)

    seen_during = []
    t = threading.Thread(target=count)
    t.start()
    try:
        # Each progress call (on this thread) records how far the other thread has got: with the GIL
        # held throughout, it could not have ticked between two of them.
        lhvis.analyze(slow_volume, progress=lambda s, d, tot: seen_during.append(len(ticks)), **SLOW)
    finally:
        stop.set()
        t.join()
    assert len(seen_during) > 3 and seen_during[-1] > seen_during[0] + 3


def test_threads_sharing_an_analysis_take_turns(slow_volume):
    a = lhvis.analyze(slow_volume)
    expected = {bw: a.cluster(bandwidth=bw).to_dict() for bw in (0.1, 0.2, 0.3)}
    results, errors = {}, []

    def work(bw):
        try:
            for _ in range(3):
                c = a.cluster(bandwidth=bw)
                results.setdefault(bw, []).append((c.to_dict(), c.labels.copy()))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(bw,)) for bw in expected]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    for bw, runs in results.items():
        for d, labels in runs:
            assert d == expected[bw]
            assert np.array_equal(labels, runs[0][1])
