"""Forked workers of ``evaluate`` and ``score`` (damperwatch._forkmap)."""

from __future__ import annotations

import os
import threading

import joblib
import pytest

from damperwatch._forkmap import fork_available, forked_map, use_fork

pytestmark = pytest.mark.skipif(not fork_available(), reason="needs the fork start method")


def _task(shared, k):
    lock, offset = shared  # a lock cannot be pickled: it was inherited with the fork
    with lock:
        if k == 7:
            raise ValueError("task 7 fails")
        return k + offset, os.getpid()


def test_results_come_in_task_order_from_other_processes():
    shared = (threading.Lock(), 100)
    results = forked_map(_task, ((k,) for k in range(6)), workers=2, shared=shared)
    assert [r for r, _ in results] == [100, 101, 102, 103, 104, 105]
    assert os.getpid() not in {pid for _, pid in results}


def test_a_task_error_is_raised_in_the_caller():
    with pytest.raises(ValueError, match="task 7 fails"):
        forked_map(_task, ((k,) for k in range(10)), workers=2, shared=(threading.Lock(), 0))


def test_other_joblib_backends_are_left_to_joblib():
    assert use_fork(2) and not use_fork(1)
    assert not use_fork(-(os.cpu_count() or 1))  # all cores but all: one worker, no fork
    with joblib.parallel_config(backend="threading"):
        assert not use_fork(2)
