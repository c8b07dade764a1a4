"""The roller-racer command."""

from __future__ import annotations

import re

import numpy as np
import pytest

from roller_racer import analysis
from roller_racer.lab import cli
from roller_racer.lab.cli import main

from extras import required_extras


def test_demo_prints_the_distance_the_oracle_drives(capsys):
    """The demo's distance against the NumPy oracle's step driven by eq. (5) typed in
    (test_analysis.family) and the gait's tracking law typed in from its docstring: the
    commanded rate (phi_gait(t + dt) - phi_observed) / dt over phid_max, clipped, with phi
    observed in float32 as the env reports it."""
    from test_analysis import family

    from numpy_oracle import TABLE_II, Oracle

    assert main(["demo", "--seconds", "5"]) == 0
    out = capsys.readouterr().out
    m = re.search(r"Distance covered in 5 s: ([0-9.]+) m", out)
    assert m, out
    oracle, (phi_g, _, _) = Oracle(TABLE_II), family(0.8, 2, 1.0)
    st = dict(p=0.0, phi=0.0, phid=0.0, psi=0.0, x=0.0, y=0.0, axis_x=1.0, axis_y=0.0)
    for k in range(250):
        phi_obs = float(np.float32(st["phi"]))
        a = float(np.float32(np.clip((phi_g((k + 1) * 0.02) - phi_obs) / 0.02 / 10.0, -1, 1)))
        st, _ = oracle.step(st, a)
    assert float(m.group(1)) == pytest.approx(np.hypot(st["x"], st["y"]), abs=6e-4)


def test_optimum_prints_the_optimiser_result(capsys):
    assert main(["optimum", "--T", "1", "--N-max", "2", "--no-collocation"]) == 0
    out = capsys.readouterr().out
    opt = analysis.optimize_family(T=1.0, N_max=2)
    assert f"N = {opt['N']}" in out and f"k_x = {opt['speed']:.4f}" in out
    stroke = analysis.optimal_stroke()
    assert f"Best stroke gait (closed form): A = {stroke['amplitude']:.4f}" in out
    assert "Optimal-control bound" not in out


def test_optimum_prints_both_bounds_for_other_limits(capsys):
    assert main(["optimum", "--phid-max", "6", "--mesh", "100"]) == 0
    out = capsys.readouterr().out
    lim = {"phid_max": 6.0}
    fam = analysis.optimize_family(limits=lim)
    stroke = analysis.optimal_stroke(limits=lim)
    assert f"k_x = {fam['speed']:.4f}" in out and f"k_x = {stroke['speed']:.4f}" in out
    m = re.search(r"Optimal-control bound \(collocation, 100 intervals.*k_x = ([0-9.]+) m/s", out)
    assert m, out
    # the collocation optimum on 100 intervals is within its mesh error of the closed form
    assert abs(float(m.group(1)) - stroke["speed"]) < 1e-3 * stroke["speed"]
    assert fam["speed"] < stroke["speed"]


def test_reproduce_writes_the_figure_and_the_table(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--points", "20"]) == 0
    assert (tmp_path / "fig3.png").stat().st_size > 10_000
    table = (tmp_path / "experiments.md").read_text().splitlines()
    assert len(table) == 5
    # the derived model's k_x for N = 5, alpha = 0.3 is in the table
    assert f"{analysis.periodic_speed(0.3, 5):.3f}" in table[2]


def test_train_compare_reproduce_work_in_an_empty_directory(tmp_path, monkeypatch):
    """Outside a checkout: the shipped configs, no training/ folder. The first command is the
    console script itself; the others run in this process, in the same empty directory
    (each console script would import torch again)."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).parent / "roller-racer"
    r = subprocess.run(
        [
            str(exe),
            "train",
            "--algo",
            "ppo",
            "--total-timesteps",
            "1024",
            "--num-envs",
            "2",
            "--run-name",
            "tiny",
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    monkeypatch.chdir(tmp_path)

    def run(*args: str) -> None:
        assert cli.main(list(args)) == 0, args

    run_dir = tmp_path / "runs" / "tiny"
    cfg = (run_dir / "config.yaml").read_text()
    assert "config_file: roller_racer/configs/ppo.yaml" in cfg
    # (compare's robustness figures are checked in test_training: two vehicles here)
    run(
        "compare",
        "runs/tiny",
        "--seconds",
        "40",
        "--tail",
        "10",
        "--gif-seconds",
        "0.5",
        "--robustness-vehicles",
        "2",
    )
    res = json.loads((run_dir / "results.json").read_text())
    assert res["ratio_to_bound"] == res["learned"]["steady_speed"] / res["bound"]
    assert (run_dir / "report.md").exists()
    # one's own config
    (tmp_path / "mine.yaml").write_text(
        (run_dir / "config.yaml")
        .read_text()
        .replace("total_timesteps: 1024", "total_timesteps: 512")
    )
    run(
        "train",
        "--algo",
        "ppo",
        "--config",
        "mine.yaml",
        "--total-timesteps",
        "512",
        "--run-name",
        "mine",
    )
    assert "config_file: mine.yaml" in (tmp_path / "runs" / "mine" / "config.yaml").read_text()
    run("reproduce", "--out", "out", "--points", "10")
    assert (tmp_path / "out" / "fig3.png").stat().st_size > 10_000
    assert not (tmp_path / "training").exists()


@pytest.mark.parametrize("command", sorted(cli._SCRIPTS))
def test_every_commands_help_prints_its_flags(command, capsys):
    """``roller-racer <command> --help`` exits 0 with the usage and every flag's help (a
    literal % in a help text once made argparse raise). A command whose extra is missing
    says which extra to install instead; where that extra is one this environment is meant
    to have (ROLLER_RACER_REQUIRE_EXTRAS), its module must import."""
    import dataclasses
    import importlib

    module_name, extra, _ = cli._SCRIPTS[command]
    try:
        module = importlib.import_module(f"roller_racer.{module_name}")
    except ImportError as e:
        assert extra not in required_extras(), f"roller_racer.{module_name} must import: {e}"
        assert cli.main([command, "--help"]) == 2
        assert f"roller-racer[{extra}]" in capsys.readouterr().err
        return
    with pytest.raises(SystemExit) as e:
        cli.main([command, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"usage: roller-racer {command}")
    for f in dataclasses.fields(module.Args):
        assert f.name.replace("_", "-") in out or f.name in out, f.name
