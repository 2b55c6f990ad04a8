"""The command line as a new user meets it (issue 19): Ctrl-C, silent no-ops, bad input."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from drake_homogame.cli import main

REPO = Path(__file__).resolve().parent.parent
HOMOGAME = [sys.executable, "-m", "drake_homogame.cli"]


def _start(args, cwd):
    """``homogame args`` in a child process, returned once its simulation has begun (the
    "Ctrl-C stops" line on stderr)."""
    proc = subprocess.Popen(HOMOGAME + args, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    line = proc.stderr.readline()
    assert "Ctrl-C stops" in line, line + proc.stderr.read()
    return proc


@pytest.mark.parametrize("args", [["--set", "game.solver=snopt"],  # a 30 s run
                                  # 16 s of simulated time, paced at real time: still running at 6 s
                                  ["--agents", "6", "--set", "game.parallel_candidates=1", "--realtime-rate", "1"]],
                         ids=["snopt", "sqp-rti-with-a-worker"])
def test_ctrl_c_ends_a_run_within_2_s_with_exit_130_and_its_metrics(tmp_path, args):
    from drake_homogame.mcap_log import read_mcap

    out = tmp_path / "run"
    proc = _start(["run", "--out", str(out), "--mcap", str(out / "run.mcap")] + args, tmp_path)
    time.sleep(6.0)  # past building the diagram (3-4 s with a worker): in the Simulator
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.monotonic() - sent < 2.0, err
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["sim_time"] < 40.0 and not metrics["success"]
    assert (out / "trajectories.csv").read_text().startswith("t,agent,x,y,theta")
    assert read_mcap(out / "run.mcap")["/R1/pose"]  # the log was closed properly
    assert metrics["sim_time"] > 0.0


def test_ctrl_c_stops_a_sweep_and_resume_finishes_it(tmp_path):
    out = tmp_path / "sweep"
    args = ["benchmark", "table1", "--trials", "4", "--controllers", "baseline", "--workers", "2",
            "--out", str(out)]
    proc = subprocess.Popen(HOMOGAME + args, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 60
    while not (results.exists() and results.read_text().count("\n") >= 1):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert time.monotonic() - sent < 2.0 and proc.returncode == 130, err
    kept = results.read_text().splitlines()
    assert 1 <= len(kept) < 4 and "rerun with --resume" in err
    assert main(args + ["--resume"]) == 0
    lines = results.read_text().splitlines()
    assert len(lines) == 4 and lines[:len(kept)] == kept


@pytest.mark.parametrize("args,message", [
    (["run", "--set", "game.top_k=abc"], "--set game.top_k: unknown field 'top_k' in game (did you mean prefilter.top_k?)"),
    (["run", "three_robot_crossing", "--agents", "5"], "--agents: give a scenario file or --seed/--agents/--walkers, not both"),
    (["run", "--walkers", "--agents", "3"], "--agents: a --walkers scenario sets its own robots (2-4), got --agents 3"),
    (["run", "--sim", "--hardware"], "--sim: give --sim or --hardware/--plant, not both"),
    (["run", "--hardware"], "--hardware: the scenario has no plant section"),
    (["run", "--realtime-rate", "-1"], "--realtime-rate: must be a number >= 0, got -1"),
    (["run", "--realtime-rate", "nan"], "--realtime-rate: must be a number >= 0, got nan"),
    (["run", "--html", "."], "--html: . is a folder; give a file name"),
    (["run", "--mcap", "."], "--mcap: . is a folder; give a file name"),
    (["plot", "no_such_run"], "RUN_DIR: no such folder 'no_such_run'"),
    (["benchmark", "timing", "--first-seed", "5"],
     "--first-seed: only table1, stress, walkers, ablations take it, not timing; got 5"),
])
def test_bad_options_get_exit_2_and_one_line(capsys, tmp_path, args, message):
    assert main(args + ["--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"homogame: error: {message}"


def test_plot_to_a_format_matplotlib_cannot_write_gets_exit_2(capsys, tmp_path):
    assert main(["run", "--set", "simulation.time_limit=0.3", "--out", str(tmp_path)]) == 0
    capsys.readouterr()
    assert main(["plot", str(tmp_path), "--out", str(tmp_path / "x.txt")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"homogame: error: --out: cannot write .txt ({tmp_path / 'x.txt'}); one of ")
    assert ".png" in err and "\n" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("text,message", [
    ("", "the file is empty (a scenario needs at least an agents list, each with a start and a goal)"),
    ("# nothing but a comment\n", "the file is empty"),
    ("agents: [{start: [0, 0, 0], goal: [4, 0]}, {start: [4, 0, 3], goal: [0, 0]}]\ngame: {top_k: 3}\n",
     "game.top_k: unknown field 'top_k' (did you mean prefilter.top_k?)"),
    ("agents: [{start: [0, 0, 0], goal: [4, 0]}, {start: [4, 0, 3], goal: [0, 0]}]\nhorizon: 20\n",
     "horizon: unknown field 'horizon' (did you mean control.horizon?)"),
])
def test_a_bad_file_gets_one_line_naming_the_file_and_the_field(capsys, tmp_path, text, message):
    path = tmp_path / "scenario.yaml"
    path.write_text(text)
    assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"homogame: error: {path}: {message}") and "\n" not in err


def test_agents_without_a_seed_runs_the_seeded_scenario_of_seed_0(capsys, tmp_path):
    assert main(["run", "--agents", "2", "--controller", "nh-orca", "--set", "simulation.time_limit=0.5",
                 "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert "random2_seed0, nh-orca" in err
    agents = json.loads((tmp_path / "o" / "metrics.json").read_text())["agents"]
    assert len(agents) == 2


def test_default_folders_of_run_and_homotopy_differ(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["homotopy"]) == 0
    assert main(["run", "--controller", "nh-orca", "--set", "simulation.time_limit=0.3"]) == 0
    assert (tmp_path / "out" / "three_robot_crossing_classes" / "paths.json").exists()
    assert (tmp_path / "out" / "three_robot_crossing_nh-orca" / "metrics.json").exists()


def test_diagram_to_a_picture_draws_it_or_says_how(tmp_path, capsys, monkeypatch):
    import shutil
    png = tmp_path / "d.png"
    if shutil.which("dot") is None:
        assert main(["diagram", "--out", str(png)]) == 2
        assert "needs Graphviz's dot (apt-get install graphviz)" in capsys.readouterr().err
        assert not png.exists()
    else:
        assert main(["diagram", "--out", str(png)]) == 0
        assert png.read_bytes()[:4] == b"\x89PNG"
    monkeypatch.setattr(shutil, "which", lambda name: None)
    assert main(["diagram", "--out", str(tmp_path / "d.svg")]) == 2
    assert main(["diagram", "--out", str(tmp_path / "d.dot")]) == 0
    assert (tmp_path / "d.dot").read_text().startswith("digraph")


def test_diagram_into_a_closed_pipe_is_not_a_traceback(tmp_path):
    """As in ``homogame diagram | head`` once head has exited: stdout's reader is gone."""
    read, write = os.pipe()
    os.close(read)
    proc = subprocess.run(HOMOGAME + ["diagram"], cwd=tmp_path, stdout=write, stderr=subprocess.PIPE, text=True)
    os.close(write)
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    assert proc.returncode == 141
