"""The command line: help, cheap start-up, errors without tracebacks."""

import json
import subprocess
import sys

import pytest

from gripflow.cli import main


def _run(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "gripflow.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_help_explains_and_imports_nothing_heavy():
    code = ("import sys; from gripflow.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "heavy = [m for m in ('torch', 'rerun', 'ray', 'pybullet') if m in sys.modules]\n"
            "print('HEAVY', heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    assert "HEAVY []" in out
    assert "collect" in out and "gripflow collect rope-thin" in out


def test_collect_help_lists_every_option():
    out = _run("collect", "--help").stdout
    for opt in ("--episodes", "--out", "--seed", "--workers", "--backend", "--address", "--overwrite", "--set"):
        assert opt in out
    assert "resumes" in out


@pytest.mark.parametrize("args, message", [
    (["collect", "nope", "--episodes", "1", "--out", "x"], "known cards: calibration"),
    (["collect", "rope-thin", "--episodes", "0", "--out", "x"], "--episodes must be at least 1"),
    (["collect", "rope-thin", "--episodes", "1", "--out", "x", "--set", "rope.links=1"], "rope.links"),
    (["info", "/nonexistent/ep.mcap"], "cannot open episode"),
])
def test_user_mistakes_get_one_clear_line(args, message, tmp_path):
    r = _run(*args)
    assert r.returncode == 2
    assert message in r.stderr and "Traceback" not in r.stderr


def test_collect_then_info(tmp_path, capsys):
    out = tmp_path / "cal"
    assert main(["collect", "calibration", "--episodes", "1", "--out", str(out), "--quiet",
                 "--set", "calibration.grid_nx=3", "--set", "calibration.grid_ny=2"]) == 0
    assert "1 episodes (1 recorded now, 0 kept), 6 frames" in capsys.readouterr().out
    assert main(["info", str(out)]) == 0
    assert "card calibration (calibration), seed 0, 1 episodes, 6 frames" in capsys.readouterr().out
    assert main(["info", str(out / "episodes" / "episode_000000.mcap")]) == 0
    assert "/camera/base/image" in capsys.readouterr().out


def test_cards_lists_and_resolves(capsys):
    assert main(["cards"]) == 0
    listing = capsys.readouterr().out
    assert "rope-thin" in listing and "calibration" in listing
    assert main(["cards", "rope-thick"]) == 0
    card = json.loads(capsys.readouterr().out)
    assert card["camera"]["width_px"] == 640 and card["rope"]["radius_m"] > 0
