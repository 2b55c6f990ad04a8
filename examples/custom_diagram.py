"""Wire the pieces by hand: two unicycle robots and the baseline potential-game MPC.

Shows the ports a custom diagram (or a hardware driver in place of the robots) connects to.

    python examples/custom_diagram.py
"""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, LogVectorOutput, Multiplexer

from drake_homogame.config import load_scenario_text
from drake_homogame.game.baseline import BaselineGame
from drake_homogame.systems import PotentialGameMpc, UnicycleRobot

scenario = load_scenario_text("""
agents:
  - {name: A, start: [-2.5, 0.1, 0.0], goal: [2.5, 0.0]}
  - {name: B, start: [2.5, -0.1, 3.14159], goal: [-2.5, 0.0]}
""")
dt = scenario.control.dt
builder = DiagramBuilder()
mpc = builder.AddNamedSystem("controller", PotentialGameMpc(BaselineGame(scenario), dt))
mux = builder.AddSystem(Multiplexer([3, 3]))
demux = builder.AddSystem(Demultiplexer([2, 2]))
builder.Connect(mux.get_output_port(0), mpc.GetInputPort("joint_state"))
builder.Connect(mpc.GetOutputPort("command"), demux.get_input_port(0))
for n, agent in enumerate(scenario.agents):
    robot = builder.AddNamedSystem(agent.name, UnicycleRobot(agent.start))
    builder.Connect(robot.GetOutputPort("state"), mux.get_input_port(n))
    builder.Connect(demux.get_output_port(n), robot.GetInputPort("command"))
logger = LogVectorOutput(mux.get_output_port(0), builder, dt)
diagram = builder.Build()

simulator = Simulator(diagram)
simulator.AdvanceTo(15.0)
states = logger.FindLog(simulator.get_context()).data().T.reshape(-1, 2, 3)
gap = np.linalg.norm(states[:, 0, :2] - states[:, 1, :2], axis=1)
print(f"final positions: {states[-1, :, :2].round(2).tolist()}, closest approach {gap.min():.2f} m")
