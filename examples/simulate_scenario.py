"""Build the diagram of a scenario, simulate it, print metrics and save a plot.

    python examples/simulate_scenario.py [SCENARIO]   # a file, or a name in diagrams/

The plot goes to out/simulate_scenario/trajectories.png (under the current folder).

With ``game.parallel_candidates`` the game starts worker processes: a script that starts
processes needs the ``if __name__ == "__main__":`` guard, and stops them when done
(``close_workers``; ``simulate`` does it itself for a diagram it builds).
"""

import sys
from pathlib import Path

from drake_homogame.config import load_scenario, scenario_path
from drake_homogame.diagram import build_diagram, close_workers, simulate
from drake_homogame.metrics import compute_metrics, format_metrics_table
from drake_homogame.plotting import plot_trajectories


def main() -> None:
    scenario = load_scenario(scenario_path(sys.argv[1] if len(sys.argv) > 1 else "three_robot_crossing"))
    scenario.simulation.time_limit = 30.0          # any field can be changed in code, too

    handles = build_diagram(scenario)              # robots + controller + loggers, wired
    try:
        print("systems:", [s.get_name() for s in handles.diagram.GetSystems()])
        result = simulate(scenario, handles)       # Simulator until all goals or the time limit
    finally:
        close_workers(handles)                     # the game's worker processes, if any
    print(format_metrics_table(compute_metrics(result)))
    out = Path("out/simulate_scenario")
    out.mkdir(parents=True, exist_ok=True)
    print("plot:", plot_trajectories(result, out / "trajectories.png"))


if __name__ == "__main__":
    main()
