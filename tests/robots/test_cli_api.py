"""``gripflow serve`` started by the command itself, and ``gripflow record`` and ``calibrate`` on what it serves."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gripflow.cli import main

KEY = "cli-key-5d0b77"


def _serve(*args, env_key=KEY):
    env = {**os.environ, "GRIPFLOW_API_KEY": env_key, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "gripflow.cli", "serve", *args, "--port", "0"], env=env,
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stderr:
        lines.append(line)
        m = re.search(r" at (http://127\.0\.0\.1:\d+) ", line)
        if m:
            return proc, m.group(1), lines
    proc.kill()
    raise AssertionError("gripflow serve did not start: " + "".join(lines))


def test_serve_then_record_then_calibrate_from_the_command_line(tmp_path, monkeypatch, capsys):
    proc, url, lines = _serve("calibration", "--set", "calibration.grid_nx=6", "--set", "calibration.grid_ny=4")
    try:
        monkeypatch.setenv("CLOUDGRIPPER_TOKEN", KEY)
        assert main(["record", "--url", url, "--policy", "calibration-grid", "--episodes", "1",
                     "--out", str(tmp_path / "cal"), "--quiet"]) == 0
        assert main(["calibrate", str(tmp_path / "cal"), "--out", str(tmp_path / "cal.json")]) == 0
        monkeypatch.setenv("CLOUDGRIPPER_TOKEN", "wrong-key")
        assert main(["record", "--url", url, "--policy", "calibration-grid", "--episodes", "1",
                     "--out", str(tmp_path / "cal2")]) == 2
    finally:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    captured = capsys.readouterr()
    assert "24 frames" in captured.out and "24 of 24 grid points" in captured.out
    assert "refused the API key" in captured.err and "wrong-key" not in captured.err
    logs = "".join(lines) + out + err + captured.out + captured.err
    assert KEY not in logs
    for f in tmp_path.rglob("*"):  # the key is never written to a file
        if f.is_file():
            assert KEY.encode() not in f.read_bytes(), f
    assert "Traceback" not in err


def test_serve_refuses_a_missing_key_and_a_card_it_cannot_drive(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("GRIPFLOW_API_KEY", raising=False)
    assert main(["serve", "rope-thin"]) == 2
    assert "needs an API key: --token-file F" in capsys.readouterr().err
    empty = tmp_path / "key"
    empty.write_text("\n")
    assert main(["serve", "rope-thin", "--token-file", str(empty)]) == 2
    assert "key file is empty" in capsys.readouterr().err
    assert main(["serve", "rope-thin", "--token-file", str(tmp_path / "nope")]) == 2
    assert "cannot read the key file" in capsys.readouterr().err
    monkeypatch.setenv("GRIPFLOW_API_KEY", "k")
    assert main(["serve", "grasp-primitives"]) == 2
    assert "gripflow serve drives calibration, push, rope cards" in capsys.readouterr().err


def test_record_refuses_a_missing_key_an_unknown_policy_and_an_unreachable_server(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("MY_TOKEN", raising=False)
    args = ["record", "--url", "http://127.0.0.1:9", "--token-env", "MY_TOKEN", "--policy", "calibration-grid",
            "--episodes", "1", "--out", str(tmp_path / "o"), "--retries", "0"]
    assert main(args) == 2
    assert "MY_TOKEN: that environment variable is not set" in capsys.readouterr().err
    monkeypatch.setenv("MY_TOKEN", "t")
    assert main(args[:5] + ["--policy", "fly"] + args[7:]) == 2
    assert "unknown --policy 'fly'" in capsys.readouterr().err
    assert main(args) == 2
    assert "cannot reach the server" in capsys.readouterr().err
    assert not Path(tmp_path / "o").exists()


@pytest.mark.parametrize("command", ["serve", "record"])
def test_help_explains(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = capsys.readouterr().out
    assert "CloudGripper" in text and ("--token-file" in text or "--token-env" in text)


def test_record_refuses_a_url_without_a_scheme_and_a_card_other_than_the_served_one(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CLOUDGRIPPER_TOKEN", KEY)
    assert main(["record", "--url", "127.0.0.1:8000", "--policy", "calibration-grid", "--episodes", "1",
                 "--out", str(tmp_path / "o")]) == 2
    assert "http://HOST:PORT" in capsys.readouterr().err
    proc, url, _ = _serve("calibration", "--set", "calibration.grid_nx=6", "--set", "calibration.grid_ny=4")
    try:
        assert main(["record", "--url", url, "--policy", "calibration-grid", "--episodes", "1", "--card",
                     "calibration", "--out", str(tmp_path / "o")]) == 2
        assert "serves card 'calibration' with other values" in capsys.readouterr().err
        assert main(["record", "--url", url, "--policy", "calibration-grid", "--episodes", "1", "--seed", "3",
                     "--out", str(tmp_path / "o")]) == 2
        assert "serves seed 0" in capsys.readouterr().err
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
