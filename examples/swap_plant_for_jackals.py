"""The same controller diagram on simulated robots and on Jackals (here: the offline rig).

Builds the diagram of diagrams/hardware/jackal_lab.yaml twice — once with UnicycleRobots, once with
JackalInterfaces on a JackalFleet talking rosbridge to FakeJackalLab on a free local port —
shows that both export the same ports, then runs the hardware one in real time, with an MCAP
log. Against real robots, drop the rig and keep the plant section's host and port.

    pip install -e ".[hardware]" && python examples/swap_plant_for_jackals.py
"""

import copy

from drake_homogame.config import load_scenario, scenario_path
from drake_homogame.diagram import build_diagram, run_on_jackals
from drake_homogame.hardware.fleet import JackalFleet
from drake_homogame.hardware.rig import FakeJackalLab
from drake_homogame.metrics import compute_metrics, format_metrics_table

scenario = load_scenario(scenario_path("jackal_lab"))
simulated = copy.deepcopy(scenario)
simulated.plant = None


def ports(diagram):
    return [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]


sim = build_diagram(simulated).diagram
hardware = build_diagram(scenario, fleet=JackalFleet(scenario)).diagram  # built, not connected
print("simulated exports:", ports(sim))
print("hardware exports: ", ports(hardware))

with FakeJackalLab.from_scenario(scenario) as lab:  # stands in for rosbridge + VICON
    scenario.plant.host, scenario.plant.port = "127.0.0.1", lab.port
    result = run_on_jackals(scenario, "out/swap_plant/run.mcap")
print(format_metrics_table(compute_metrics(result)))
print("MCAP log: out/swap_plant/run.mcap (open it in Foxglove)")
