"""The output lock: one live writer, the holder's PID in the refusal, a dead holder's lock taken over."""

import os
import subprocess
import sys
import time

import pytest

from gripflow.datasets.lock import OutputLock, sibling_lock_path
from gripflow.errors import LockedError

_HOLD = ("import sys, time\nfrom gripflow.datasets.lock import OutputLock\n"
         "lock = OutputLock(sys.argv[1], 'x').acquire()\nprint('held', flush=True)\ntime.sleep(60)\n")


def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path):
    path = tmp_path / ".gripflow.lock"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(LockedError, match=f"PID {holder.pid}"):
            OutputLock(path, "the collection").acquire()
    finally:
        holder.kill()
        holder.wait()
    # the kernel dropped the dead holder's lock: the file it left is taken over
    assert path.exists()
    with OutputLock(path, "the collection"):
        assert path.read_text().strip() == str(os.getpid())
    assert not path.exists()


def test_a_stale_lock_file_from_a_dead_process_is_taken_over(tmp_path):
    path = tmp_path / ".gripflow.lock"
    path.write_text("999999999\n")
    with OutputLock(path, "x"):
        assert path.read_text().strip() == str(os.getpid())


def test_the_lock_is_reentrant_in_one_process(tmp_path):
    path = sibling_lock_path(tmp_path / "ds")
    assert path == tmp_path / ".ds.lock"
    with OutputLock(path, "x"):
        with OutputLock(path, "x"):
            pass
        assert path.exists()
    assert not path.exists()


def test_a_collection_in_progress_refuses_a_second_one(tmp_path, small_rope_card):
    from gripflow.collectors.run import collect

    out = tmp_path / "c"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(out / ".gripflow.lock")], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        t0 = time.perf_counter()
        with pytest.raises(LockedError, match=f"{out} \\(a collection\\): another gripflow process \\(PID {holder.pid}\\)"):
            collect(small_rope_card, out, episodes=1)
        assert time.perf_counter() - t0 < 5
        assert sorted(p.name for p in out.iterdir()) == [".gripflow.lock"]  # nothing of the holder's touched
    finally:
        holder.kill()
        holder.wait()
    assert collect(small_rope_card, out, episodes=1).recorded == 1
    assert not (out / ".gripflow.lock").exists()
