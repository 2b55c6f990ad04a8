"""A run's folder (``homogame run --out DIR``): ``metrics.json``, ``trajectories.csv`` and
``scenario.yaml`` (the scenario as run, presets and --set applied), and ``load_run``, which
reads them back for ``homogame plot`` / ``homogame replay`` or a script::

    from drake_homogame.run_files import load_run
    from drake_homogame.plotting import plot_trajectories
    plot_trajectories(load_run("out/three_robot_crossing_homotopy"), "again.png")
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .config import ScenarioError, load_scenario_text, scenario_to_yaml
from .metrics import write_metrics

RUN_FILES = ("metrics.json", "trajectories.csv", "scenario.yaml")


def write_trajectories_csv(result, path: Path) -> None:
    """One row per sample and agent: t, agent, x, y, theta."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "agent", "x", "y", "theta"])
        for k, t in enumerate(result.times):
            for n, agent in enumerate(result.scenario.agents):
                x, y, th = result.states[k, n]
                w.writerow([f"{t:.3f}", agent.name, f"{x:.5f}", f"{y:.5f}", f"{th:.5f}"])


def write_run(result, metrics: dict, out: Path) -> None:
    """The run's files in ``out`` (``RUN_FILES``)."""
    write_metrics(metrics, out / "metrics.json")
    write_trajectories_csv(result, out / "trajectories.csv")
    (out / "scenario.yaml").write_text(scenario_to_yaml(result.scenario))


def load_run(run_dir: str | Path):
    """The ``SimulationResult`` of a saved run (trajectories, scenario, name, controller,
    times; no commands or diagnostics). Raises ScenarioError, one line, for a folder that
    is not a run's."""
    from .diagram import SimulationResult

    folder = Path(run_dir)
    if not folder.is_dir():
        raise ScenarioError(f"RUN_DIR: no such folder {str(folder)!r}")
    missing = [f for f in RUN_FILES if not (folder / f).is_file()]
    if missing:
        raise ScenarioError(f"RUN_DIR: {str(folder)!r} has no {missing[0]} (a folder written by homogame run)")
    try:
        metrics = json.loads((folder / "metrics.json").read_text())
        scenario = load_scenario_text((folder / "scenario.yaml").read_text(), str(folder / "scenario.yaml"))
        names = scenario.agent_names
        with open(folder / "trajectories.csv", newline="") as f:
            rows = list(csv.DictReader(f))
        times = np.array([float(r["t"]) for r in rows[::len(names)]])
        states = np.array([[float(r[k]) for k in ("x", "y", "theta")] for r in rows])
        if [r["agent"] for r in rows] != names * len(times):
            raise ValueError("its rows are not one per sample and agent, in the scenario's order")
    except ScenarioError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ScenarioError(f"RUN_DIR: cannot read {str(folder)!r}: {' '.join(str(exc).split())}") from None
    return SimulationResult(
        scenario=scenario, controller=metrics.get("controller", scenario.controller), times=times,
        states=states.reshape(len(times), len(names), 3), command_times=np.zeros(0),
        commands=np.zeros((0, len(names), 2)), diagnostics={}, wall_time=float(metrics.get("wall_time", 0.0)),
        sim_time=float(metrics.get("sim_time", times[-1] if len(times) else 0.0)),
        termination=metrics.get("termination", ""), name=metrics.get("scenario", ""))
