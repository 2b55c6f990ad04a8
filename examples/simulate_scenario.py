"""Build the diagram of a scenario, simulate it, print metrics and save a plot.

    python examples/simulate_scenario.py [diagrams/three_robot_crossing.yaml]

With ``game.parallel_candidates`` the game starts worker processes: a script that starts
processes needs the ``if __name__ == "__main__":`` guard, and stops them when done
(``close_workers``; ``simulate`` does it itself for a diagram it builds).
"""

import sys
from pathlib import Path

from drake_homogame.config import load_scenario
from drake_homogame.diagram import build_diagram, close_workers, simulate
from drake_homogame.metrics import compute_metrics, format_metrics_table
from drake_homogame.plotting import plot_trajectories


def main() -> None:
    path = Path(sys.argv[1] if len(sys.argv) > 1 else
                Path(__file__).resolve().parent.parent / "diagrams" / "three_robot_crossing.yaml")
    scenario = load_scenario(path)
    scenario.simulation.time_limit = 30.0          # any field can be changed in code, too

    handles = build_diagram(scenario)              # robots + controller + loggers, wired
    try:
        print("systems:", [s.get_name() for s in handles.diagram.GetSystems()])
        result = simulate(scenario, handles)       # Simulator until all goals or the time limit
    finally:
        close_workers(handles)                     # the game's worker processes, if any
    print(format_metrics_table(compute_metrics(result)))
    print("plot:", plot_trajectories(result, Path("trajectories_example.png")))


if __name__ == "__main__":
    main()
