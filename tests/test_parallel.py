"""The local task runner: in-process for one worker unless asked, processes otherwise."""

import os

import pytest

from gripflow.errors import CollectError
from gripflow.parallel import run_tasks


def _pid_times(x: int) -> tuple[int, int]:
    return os.getpid(), 3 * x


def test_one_worker_runs_in_this_process_unless_processes_is_asked():
    here = os.getpid()
    inline = list(run_tasks(_pid_times, [(1,), (2,)], workers=1))
    assert inline == [(here, 3), (here, 6)]
    apart = list(run_tasks(_pid_times, [(1,), (2,), (3,)], workers=1, processes=True))
    assert sorted(v for _, v in apart) == [3, 6, 9]
    assert {pid for pid, _ in apart} != {here} and len({pid for pid, _ in apart}) == 1


def test_two_workers_return_every_result():
    out = list(run_tasks(_pid_times, [(i,) for i in range(6)], workers=2))
    assert sorted(v for _, v in out) == [0, 3, 6, 9, 12, 15]
    assert os.getpid() not in {pid for pid, _ in out}


def test_bad_arguments_are_refused():
    with pytest.raises(CollectError, match="workers"):
        list(run_tasks(_pid_times, [(1,)], workers=0))
    with pytest.raises(CollectError, match="backend"):
        list(run_tasks(_pid_times, [(1,)], backend="slurm"))


@pytest.mark.parametrize("workers", [1, 2])
def test_calls_are_consumed_lazily(workers):
    pulled = []

    def calls():
        for i in range(10 ** 9):  # as good as endless: a materialised list would never finish
            pulled.append(i)
            yield (i,)

    runner = run_tasks(_pid_times, calls(), workers=workers)
    first = [next(runner) for _ in range(3)]
    runner.close()
    assert all(v % 3 == 0 and v // 3 in pulled for _, v in first)
    assert len(pulled) <= 3 + 2 * workers
