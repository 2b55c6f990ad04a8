# The paper's irrational case: the representative crossing (three_robot_crossing.yaml) with R3
# scripted. R3 ignores the game: it walks at 0.45 m/s into the middle of the crossing, where
# the straight lines of R1 and R2 meet, and stays there. R3 is never commanded; by default it
# is predicted at constant velocity from its observed poses (`prediction.mode`); with
# `--preset paper` (`prediction: {mode: player}`) the robots treat it as a player heading to
# its goal, as in the paper.
agents:
  - name: R1
    start: [-3.5, -0.3, 0.0]
    goal: [3.0, 0.4]
  - name: R2
    start: [1.3, -2.6, 2.0]
    goal: [-1.6, 2.9]
  - name: R3
    start: [1.9, 3.0, -2.1]
    goal: [-1.3, -2.5]
    scripted: {waypoints: [[0.9, 1.2], [0.15, 0.05]], speed: 0.45}
