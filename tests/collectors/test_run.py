"""Collections with both backends: determinism, resume, manifest, faults."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from gripflow.collectors.run import collect
from gripflow.datasets import card_to_dict, load_manifest, open_episode
from gripflow.errors import CollectError, OutputError
from tests.conftest import SMALL


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    yield ray
    ray.shutdown()


@pytest.fixture(params=["local", "ray"])
def backend(request):
    if request.param == "ray":
        request.getfixturevalue("ray_cluster")
    return request.param


def _digests(out: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((out / "episodes").glob("*"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory, small_rope_card):
    """An uninterrupted single-process collection every other run must reproduce."""
    out = tmp_path_factory.mktemp("reference")
    collect(small_rope_card, out, episodes=4, seed=5)
    return out


def test_two_workers_give_the_same_dataset(tmp_path, backend, small_rope_card, reference):
    summary = collect(small_rope_card, tmp_path, episodes=4, seed=5, workers=2, backend=backend)
    assert summary.recorded == 4 and summary.episodes == 4 and summary.frames > 0
    assert _digests(tmp_path) == _digests(reference)
    manifest = load_manifest(tmp_path)
    assert [e.index for e in manifest.episodes] == [0, 1, 2, 3]
    assert all(e.seed == 5 and e.status == "ok" for e in manifest.episodes)
    assert sum(e.frames for e in manifest.episodes) == summary.frames


def test_rerun_skips_finished_and_extends(tmp_path, backend, small_rope_card, reference):
    collect(small_rope_card, tmp_path, episodes=2, seed=5, workers=2, backend=backend)
    before = _digests(tmp_path)
    again = collect(small_rope_card, tmp_path, episodes=4, seed=5, workers=2, backend=backend)
    assert (again.skipped, again.recorded) == (2, 2)
    after = _digests(tmp_path)
    assert {k: after[k] for k in before} == before
    assert after == _digests(reference)


def test_stale_partial_and_torn_file_are_redone(tmp_path, backend, small_rope_card, reference):
    collect(small_rope_card, tmp_path, episodes=4, seed=5, backend=backend)
    ep = tmp_path / "episodes"
    (ep / "episode_000002.mcap").rename(ep / "episode_000002.mcap.partial")
    torn = ep / "episode_000003.mcap"
    torn.write_bytes(torn.read_bytes()[:5000])
    summary = collect(small_rope_card, tmp_path, episodes=4, seed=5, backend=backend)
    assert summary.recorded == 2
    assert _digests(tmp_path) == _digests(reference)


def test_other_card_or_seed_is_refused_unless_overwrite(tmp_path, small_rope_card):
    collect(small_rope_card, tmp_path, episodes=1, seed=5)
    with pytest.raises(CollectError, match="--overwrite"):
        collect(small_rope_card, tmp_path, episodes=1, seed=6)
    s = collect(small_rope_card, tmp_path, episodes=1, seed=6, overwrite=True)
    assert s.recorded == 1 and load_manifest(tmp_path).seed == 6


@pytest.mark.parametrize("n", [0, -3])
def test_no_episodes_is_an_error(tmp_path, small_rope_card, n):
    with pytest.raises(CollectError, match="between 1 and 1,000,000"):
        collect(small_rope_card, tmp_path, episodes=n)


def test_unwritable_output_names_the_directory(tmp_path, small_rope_card):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(OutputError, match=str(blocker / "out")):
        collect(small_rope_card, blocker / "out", episodes=1)


def test_disk_full_keeps_finished_episodes(tmp_path, small_rope_card):
    if os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1500k", "tmpfs", str(mnt)]).returncode != 0:
        pytest.skip("cannot mount tmpfs here")
    try:
        with pytest.raises(OutputError, match="disk full") as info:
            collect(small_rope_card, mnt, episodes=20, seed=5)
        assert "resume" in str(info.value)
        finished = sorted((mnt / "episodes").glob("*.mcap"))
        assert finished and not list((mnt / "episodes").glob("*.partial"))
        for path in finished:
            with open_episode(path) as ep:
                assert len(ep) == ep.summary.frames > 0
        assert len(load_manifest(mnt).episodes) == len(finished)
    finally:
        subprocess.run(["umount", str(mnt)])


def _cli(out: Path, episodes: int, *extra: str) -> list[str]:
    args = [sys.executable, "-m", "gripflow.cli", "collect", "rope-standard", "--episodes", str(episodes),
            "--out", str(out), "--seed", "5", "--quiet"]
    for key, value in SMALL.items():
        args += ["--set", f"{key}={value}"]
    return args + list(extra)


def _wait_for(predicate, timeout_s=120.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return False


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["kill-9", "ctrl-c"])
def test_interrupted_cli_run_resumes_to_the_same_dataset(tmp_path, reference, sig):
    out = tmp_path / "run"
    proc = subprocess.Popen(_cli(out, 4, "--workers", "2"), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    ep = out / "episodes"
    started = _wait_for(lambda: ep.exists() and any(ep.glob("*.mcap")) and any(ep.glob("*.partial")))
    assert started, "the collection never had a finished and a running episode at once"
    os.killpg(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    if sig == signal.SIGINT:
        assert proc.returncode == 130
        assert "run the same command again to resume" in err and "Traceback" not in err
        assert not list(ep.glob("*.partial"))
    finished = len(list(ep.glob("*.mcap")))
    assert 1 <= finished < 4
    resumed = subprocess.run(_cli(out, 4), capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{4 - finished} recorded now, {finished} kept" in resumed.stdout
    assert _digests(out) == _digests(reference)


def test_ray_retries_an_episode_whose_worker_dies(tmp_path, ray_cluster, small_rope_card, reference):
    card = load_card_long(small_rope_card)
    out = tmp_path / "ray"
    result = {}
    thread = threading.Thread(target=lambda: result.update(s=collect(card, out, episodes=2, seed=5, backend="ray")))
    thread.start()
    victim = None
    deadline = time.monotonic() + 60
    while victim is None and time.monotonic() < deadline:
        victim = _find_process("ray::record_one")
        time.sleep(0.05)
    assert victim is not None, "no Ray worker ran the episode task"
    os.kill(victim, signal.SIGKILL)
    thread.join(timeout=300)
    summary = result["s"]
    assert summary.episodes == 2 and all(e.status == "ok" for e in load_manifest(out).episodes)
    fresh = tmp_path / "local"
    collect(card, fresh, episodes=2, seed=5)
    assert _digests(out) == _digests(fresh)


def load_card_long(card):
    """The small card with longer episodes, so a worker can be caught mid-task."""
    from gripflow.datasets import card_from_dict

    data = card_to_dict(card)
    data["episode"].update(waypoints_min=30, waypoints_max=30)
    return card_from_dict(data)


def _find_process(title: str) -> int | None:
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if cmd.startswith(title.encode()):
            return int(pid)
    return None


def test_a_cold_kernel_cache_is_announced_once_before_recording(tmp_path, small_rope_card, monkeypatch):
    import gripflow.collectors.run as run

    heard = []
    monkeypatch.setattr(run, "kernels_cached", lambda: False)
    collect(small_rope_card, tmp_path / "a", episodes=1, notice=heard.append)
    assert len(heard) == 1 and "compiling" in heard[0]
    monkeypatch.setattr(run, "kernels_cached", lambda: True)
    collect(small_rope_card, tmp_path / "b", episodes=1, notice=heard.append)
    collect(small_rope_card, tmp_path / "a", episodes=1, notice=heard.append)  # nothing to record: no wait
    assert len(heard) == 1


def test_a_copied_in_episode_of_another_card_is_refused_not_kept(tmp_path, small_rope_card, small_calibration_card):
    collect(small_calibration_card, tmp_path / "cal", episodes=1, seed=5)
    out = tmp_path / "c"
    collect(small_rope_card, out, episodes=1, seed=5)
    foreign = out / "episodes" / "episode_000001.mcap"
    foreign.write_bytes((tmp_path / "cal" / "episodes" / "episode_000000.mcap").read_bytes())
    before = foreign.read_bytes()
    with pytest.raises(CollectError, match="episode_000001.mcap: an episode of card 'calibration'"):
        collect(small_rope_card, out, episodes=2, seed=5)
    assert foreign.read_bytes() == before


def test_overwrite_removes_only_what_gripflow_wrote(tmp_path, small_rope_card):
    notes = tmp_path / "notes"
    (notes / "episodes").mkdir(parents=True)
    (notes / "episodes" / "field-notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="not a gripflow collection"):
        collect(small_rope_card, notes, episodes=1, overwrite=True)
    assert (notes / "episodes" / "field-notes.txt").read_text() == "mine"
    out = tmp_path / "c"
    collect(small_rope_card, out, episodes=2, seed=5)
    (out / "episodes" / "README.txt").write_text("kept")
    (out / "calibration.json").write_text("{}")
    s = collect(small_rope_card, out, episodes=1, seed=6, overwrite=True)
    assert s.recorded == 1
    assert sorted(p.name for p in (out / "episodes").iterdir()) == ["README.txt", "episode_000000.mcap"]
    assert (out / "calibration.json").read_text() == "{}"


def test_an_absurd_episode_count_is_refused_at_once(tmp_path, small_rope_card):
    t0 = time.perf_counter()
    with pytest.raises(CollectError, match="between 1 and 1,000,000"):
        collect(small_rope_card, tmp_path / "c", episodes=10 ** 12)
    with pytest.raises(CollectError, match="--seed"):
        collect(small_rope_card, tmp_path / "c", episodes=1, seed=-1)
    assert time.perf_counter() - t0 < 1 and not (tmp_path / "c").exists()


def test_non_finite_card_values_are_refused(small_rope_card):
    from gripflow.datasets import load_card
    from gripflow.errors import CardError

    with pytest.raises(CardError) as info:
        load_card("rope-thin", overrides={"episode.push_share": float("nan"), "camera.fx_px": float("inf"),
                                          "real_pose_period_s": float("inf"), "camera.position_m": [0.1, -float("inf"), -0.1]})
    message = str(info.value)
    assert "4 problems" in message and "\n" not in message
    for field in ("episode.push_share", "camera.fx_px", "real_pose_period_s", "camera.position_m[1]"):
        assert f"{field}: " in message and "not a finite number" in message
