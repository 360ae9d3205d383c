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
            "heavy = [m for m in ('torch', 'rerun', 'ray', 'pybullet', 'numba', 'numpy', 'mcap', 'cv2') if m in sys.modules]\n"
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
    (["collect", "rope-thin", "--episodes", "0", "--out", "x"], "--episodes: must be from 1 to 1000000"),
    (["collect", "rope-thin", "--episodes", "1", "--out", "x", "--set", "rope.links=1"], "rope.links"),
    (["info", "/nonexistent/ep.mcap"], "cannot open episode"),
    (["view", "/nonexistent/thing"], "no such file or directory"),
    (["stats", "/tmp", "--out", "x"], "not a LeRobot v3.0 dataset"),
    (["train", "graphdlo", "/nonexistent/ds", "--out", "x"], "is /nonexistent/ds a LeRobot dataset"),
    (["eval", "graphdlo", "/nonexistent/run", "/nonexistent/ds"], "a `gripflow train` run"),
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


def test_cards_lists_kinds_and_cards_and_resolves(capsys):
    from gripflow.datasets.card import known_cards
    from gripflow.datasets.tasks import TASKS

    assert main(["cards"]) == 0
    listing = capsys.readouterr().out
    kinds, cards = listing.split("cards:")
    for kind in TASKS:
        assert f"  {kind} " in kinds
    for name in known_cards():
        assert f"  {name} " in cards
    # the kinds line up in one column, however long a card's name
    from gripflow.datasets.card import load_card

    rows = [r for r in cards.splitlines() if r.strip()]
    starts = {r.index(f" {load_card(r.split()[0]).kind} ", len(r.split()[0]) + 2) for r in rows}
    assert len(rows) == len(known_cards()) and len(starts) == 1
    assert "gripflow calibrate" in kinds and "train graphdlo" in kinds
    assert main(["cards", "rope-thick"]) == 0
    card = json.loads(capsys.readouterr().out)
    assert card["camera"]["width_px"] == 640 and card["rope"]["radius_m"] > 0


def test_every_command_has_help():
    for cmd in (["train"], ["train", "graphdlo"], ["eval", "graphdlo", "r"], ["view"], ["stats"], ["info"],
                ["label"], ["calibrate"], ["cards"], ["demo"]):
        r = _run(*cmd, "--help")
        usage = "usage: gripflow " + " ".join(cmd[:2] if cmd[0] == "train" else cmd[:1])
        assert r.returncode == 0 and usage in r.stdout, r.stderr


def test_train_help_lists_each_kinds_models_and_each_model_its_options():
    from gripflow.models.spec import model_specs

    listing = _run("train", "--help").stdout
    specs = model_specs()
    assert specs, "no task declares a model"
    for spec in specs.values():
        assert f"{spec.kind}" in listing and spec.name in listing and spec.summary in listing
        own = _run("train", spec.name, "--help").stdout
        for flag in [o.flag for o in spec.options] + ["--out", "--minutes", "--epochs", "--lr", "--overwrite"]:
            assert flag in own, (spec.name, flag)
    r = _run("train", "nosuchmodel", "ds", "--out", "x")
    assert r.returncode == 2 and "graphdlo" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_train_and_eval_with_units(label_raw, tmp_path, capsys):
    import shutil

    from tests.models.rope.test_graphdlo import _dynamics_dataset

    root = _dynamics_dataset(tmp_path / "ds")
    # the units gripflow label records: the enclosure the coordinates are normalised over, and the calibration
    shutil.copyfile(label_raw / "calib.json", root / "meta" / "calibration.json")
    meta = json.loads((root / "meta" / "gripflow.json").read_text()) if (root / "meta" / "gripflow.json").exists() else {}
    meta.update({"normaliser": {"x_m": [0.0, 0.22], "y_m": [0.0, 0.16]},
                 "calibration": {"copy": "meta/calibration.json"}})
    (root / "meta" / "gripflow.json").write_text(json.dumps(meta))
    run = tmp_path / "run"
    assert main(["train", "graphdlo", str(root), "--out", str(run), "--minutes", "0.05", "--horizon", "3",
                 "--hidden", "16", "--quiet"]) == 0
    assert "Evaluate: gripflow eval graphdlo" in capsys.readouterr().out
    assert main(["eval", "graphdlo", str(run), str(root), "--json", str(tmp_path / "e.json")]) == 0
    out = capsys.readouterr().out
    assert "static" in out and "rigid_follow" in out and "model / best baseline" in out and "mm" in out
    table = json.loads((tmp_path / "e.json").read_text())
    assert {"h1_error_ratio", "errors"} <= set(table) and len(table["errors"]["mm"]["model"]) == 3
    assert table["errors"]["px"]["static"][0] > 0
    assert main(["train", "graphdlo", str(root), "--out", str(run), "--minutes", "0.01", "--quiet"]) == 2
    assert "pass --overwrite" in capsys.readouterr().err
    assert main(["train", "graphdlo", str(root), "--out", str(tmp_path / "r2"), "--horizon", "40", "--quiet"]) == 2
    assert "choose a horizon below 40" in capsys.readouterr().err


def test_view_and_stats_on_a_labelled_dataset(label_dataset, tmp_path, capsys):
    root, _ = label_dataset
    assert main(["stats", str(root), "--out", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "rope_length.png").exists()
    assert main(["view", str(root), "--episode", "0", "--save", str(tmp_path / "v.rrd")]) == 0
    assert (tmp_path / "v.rrd").stat().st_size > 10_000
    assert main(["view", str(root), "--episode", "4", "--save", str(tmp_path / "v.rrd")]) == 2
    assert "out of range" in capsys.readouterr().err
