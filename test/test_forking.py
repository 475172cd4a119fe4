"""Shares of the NumPy kernel's work in forked processes (core/forking.py): results, progress,
cancels and failures, and ratings bit-identical to one process's."""
import os
import signal
import time

import numpy as np
import pytest

from terrain_sketch.core import forking, rating

pytestmark = pytest.mark.skipif(not forking.available(),
                                reason="forked shares need Linux (and TERRAIN_SKETCH_FORK unset)")


def assert_reaped(pid):
    """pid has ended and been waited for: no such process, not even a zombie."""
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def pid_share(shape):
    return shape, lambda progress: np.full(shape, float(os.getpid()))


def test_shares_run_in_distinct_children_in_order(forked_children):
    shapes = [(2, 3), (1, 3), (4, 5)]
    results = forking.run([pid_share(shape) for shape in shapes], lambda fraction: None)
    assert [r.shape for r in results] == shapes
    assert results[0][0, 0] == os.getpid()  # the first share runs here
    children = [int(r[0, 0]) for r in results[1:]]
    assert children == forked_children and len(set(children)) == 2 and os.getpid() not in children
    for r in results:
        assert np.all(r == r[0, 0])
    for pid in forked_children:
        assert_reaped(pid)


def test_progress_of_a_child_reaches_report(tmp_path):
    """A child's progress (0.5 of its share, the first share done: 0.75 of all) is reported
    here while the child runs: the child waits for the file report makes on seeing it."""
    seen = tmp_path / "seen"

    def child(progress):
        progress(0.5)
        deadline = time.monotonic() + 30
        while not seen.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        return np.full((2, 2), 1.0 if seen.exists() else -1.0)

    fractions = []

    def report(fraction):
        fractions.append(fraction)
        if fraction == 0.75:
            seen.touch()

    first, second = forking.run([((1, 1), lambda progress: np.zeros((1, 1))),
                                 ((2, 2), child)], report)
    assert 0.75 in fractions
    np.testing.assert_array_equal(second, np.ones((2, 2)))


def test_a_cancel_kills_and_reaps_the_children(forked_children, tmp_path):
    """The children are killed (they never get to write their marker), not waited for."""
    class Cancelled(Exception):
        pass

    def report(fraction):
        raise Cancelled()

    def slow(progress):
        time.sleep(20)
        (tmp_path / str(os.getpid())).touch()
        return np.zeros((1, 1))

    with pytest.raises(Cancelled):
        forking.run([((1, 1), lambda progress: np.zeros((1, 1))), ((1, 1), slow),
                     ((1, 1), slow)], report)
    assert len(forked_children) == 2
    for pid in forked_children:
        assert_reaped(pid)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("how", ["raises", "killed"])
def test_a_failed_child_share_is_run_again_here(forked_children, how):
    parent = os.getpid()

    def fragile(progress):
        if os.getpid() != parent:
            if how == "raises":
                raise MemoryError("in the child only")
            os.kill(os.getpid(), signal.SIGKILL)
        return np.full((3, 2), 7.0)

    first, second = forking.run([((1, 1), lambda progress: np.zeros((1, 1))),
                                 ((3, 2), fragile)], lambda fraction: None)
    np.testing.assert_array_equal(second, np.full((3, 2), 7.0))
    assert len(forked_children) == 1 and forked_children.failed == 1
    assert_reaped(forked_children[0])


def test_an_error_everywhere_is_raised_here():
    def broken(progress):
        raise ValueError("bad share")

    with pytest.raises(ValueError, match="bad share"):
        forking.run([((1, 1), lambda progress: np.zeros((1, 1))), ((1, 1), broken)],
                    lambda fraction: None)


@pytest.mark.parametrize("call", ["fork", "pipe"])
def test_no_fork_possible_runs_the_shares_here(monkeypatch, call):
    def refuse():
        raise OSError(24, "Too many open files")

    monkeypatch.setattr(forking.os, call, refuse)
    results = forking.run([pid_share((1, 2)), pid_share((2, 2))], lambda fraction: None)
    assert all(np.all(r == os.getpid()) for r in results)


def test_children_reaped_by_someone_else_still_deliver(forked_children):
    """With SIGCHLD ignored the system reaps the children itself (os.waitpid then fails):
    their shares still count, nothing is run twice."""
    before = signal.signal(signal.SIGCHLD, signal.SIG_IGN)
    try:
        results = forking.run([pid_share((1, 2)), pid_share((2, 2))], lambda fraction: None)
    finally:
        signal.signal(signal.SIGCHLD, before)
    assert results[1][0, 0] == forked_children[0] and forked_children.failed == 0


def test_descriptors_beyond_1024(forked_children):
    """A process with many files open (a QGIS project of many layers) still waits for its
    children (select.select cannot watch a descriptor from 1024 on)."""
    import resource

    soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft < 1200:
        pytest.skip(f"only {soft} open files allowed")
    opened = []
    try:
        while not opened or opened[-1] < 1100:
            opened.append(os.open(os.devnull, os.O_RDONLY))
        results = forking.run([pid_share((1, 2)), pid_share((2, 2))], lambda fraction: None)
    finally:
        for fd in opened:
            os.close(fd)
    assert results[1][0, 0] == forked_children[0] and forked_children.failed == 0


def test_forked_from_another_thread(forked_children):
    """As in the desktop, where an algorithm runs on a task's thread."""
    import threading

    got = []
    worker = threading.Thread(target=lambda: got.append(forking.run(
        [pid_share((1, 2)), pid_share((2, 2))], lambda fraction: None)))
    worker.start()
    worker.join(60)
    (results,) = got
    assert results[0][0, 0] == os.getpid() and results[1][0, 0] == forked_children[0]
    assert forked_children.failed == 0


def test_the_environment_can_turn_forking_off(monkeypatch):
    monkeypatch.setenv(forking.VARIABLE, "0")
    assert not forking.available()
    monkeypatch.setenv(forking.VARIABLE, "1")
    assert forking.available()


@pytest.mark.parametrize("metric", rating.METRICS)
def test_forked_ratings_are_bit_identical(metric, monkeypatch, forked_children):
    """rate_dem on 1, 2 and 3 shares, forked (the thresholds made small so that this grid
    and its chunks are split), gives the ratings of one process bit for bit."""
    rng = np.random.default_rng(3000 + metric)
    z = np.cumsum(rng.integers(-2, 3, (230, 190)), axis=1).astype(float)
    z[rng.random(z.shape) < 0.02] = np.nan
    spacing = rng.uniform(20.0, 35.0, z.shape[0])
    one = rating.rate_dem(z, metric=metric, row_spacing=spacing, col_spacing=30.0,
                          kernel="numpy", threads=1)
    assert forked_children == []
    monkeypatch.setattr(rating, "MIN_PROFILES_PER_PROCESS", 16)
    monkeypatch.setattr(rating, "MIN_CELLS_PER_PROCESS", 1000)
    for threads, chunk_cells, forks in ((2, None, 1), (3, None, 2), (3, 30_000, 6)):
        # 30,000 cells: chunks of 130, 130, 130 and 30 profiles (the last too small to split).
        forked_children.clear()
        many = rating.rate_dem(z, metric=metric, row_spacing=spacing, col_spacing=30.0,
                               kernel="numpy", threads=threads, chunk_cells=chunk_cells)
        assert len(forked_children) == forks and forked_children.failed == 0
        for a, b in zip(one, many):
            np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))


def test_small_chunks_are_not_forked(forked_children):
    """Below MIN_PROFILES_PER_PROCESS profiles or MIN_CELLS_PER_PROCESS cells a share, a
    fork costs more than it gains: the chunk is rated here."""
    rng = np.random.default_rng(5)
    few_profiles = rng.random((100, 3000))  # 300,000 cells, but 100 profiles
    few_cells = rng.random((400, 400))  # 400 profiles, but 160,000 cells
    assert few_profiles.shape[0] < 2 * rating.MIN_PROFILES_PER_PROCESS
    assert few_cells.size < 2 * rating.MIN_CELLS_PER_PROCESS
    for z in (few_profiles, few_cells):
        rating.rate_profiles(z, kernel="numpy", threads=2)
    assert forked_children == []
    rating.rate_profiles(np.vstack([few_cells, few_cells]), kernel="numpy", threads=2)
    assert len(forked_children) == 1


def test_forked_rating_is_cancelled(monkeypatch, forked_children):
    monkeypatch.setattr(rating, "MIN_CELLS_PER_PROCESS", 1000)
    z = np.random.default_rng(6).random((300, 200))
    seen = []

    def cancel_midway(fraction):
        seen.append(fraction)
        return fraction < 0.2

    with pytest.raises(rating.Cancelled):
        rating.rate_dem(z, progress=cancel_midway, kernel="numpy", threads=2)
    assert 0.2 <= seen[-1] < 1.0 and forked_children
    for pid in forked_children:
        assert_reaped(pid)
