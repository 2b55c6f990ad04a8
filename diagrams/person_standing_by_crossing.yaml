# Issue 16's case: the representative crossing of R1 and R2 (three_robot_crossing.yaml) with a
# person H standing beside it, about 1 m from both robots' straight lines, who never moves. H is scripted
# and never commanded; by default it is predicted (constant velocity: it stands), so the
# robots pass it. With `prediction: {mode: player}` (the paper's model, `--preset paper`) H is
# a player with its YAML goal where it stands, and the game expects it to step aside.
agents:
  - {name: R1, start: [-3.5, -0.3, 0.0], goal: [3.0, 0.4]}
  - {name: R2, start: [1.3, -2.6, 2.0], goal: [-1.6, 2.9]}
  - name: H
    start: [0.6, 1.1, 0.0]
    goal: [0.6, 1.1]
    scripted: {waypoints: [[0.6, 1.1]], speed: 0.3}
simulation: {time_limit: 40.0}
