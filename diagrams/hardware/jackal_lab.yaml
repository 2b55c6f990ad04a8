# The paper's hardware trial: two Clearpath Jackals cross a VICON room while a person, tracked
# by VICON but never commanded, walks through the middle. `homogame run jackal_lab --hardware`
# drives the real robots (README "Running on Jackals"); `homogame run jackal_lab` simulates the
# same file (the person then walks the `scripted` waypoints, as `homogame rig` does).
agents:                 # the robots of irrational_crossing.yaml (paper Fig. 4b)
  - name: R1
    start: [-3.5, -0.3, 0.0]
    goal: [3.0, 0.4]
  - name: R2
    start: [1.3, -2.6, 2.0]
    goal: [-1.6, 2.9]
  - name: H             # the pedestrian: observed only (no cmd_vel_topic below), so predicted
                        # (prediction.mode, constant velocity from its VICON poses), never a
                        # player; in the rig and in simulation walks next to the crossing and
                        # stands there
    start: [1.9, 3.0, -2.1]
    goal: [-1.3, -2.5]  # used only with prediction.mode: player (the paper's model)
    scripted: {waypoints: [[0.9, 1.2]], speed: 0.35}
game:
  solver: sqp-rti     # one QP per tick and candidate: a tick fits in dt = 0.1 s (issue 8)
simulation:
  time_limit: 40.0
prediction:
  mode: constant-velocity   # the person: its velocity estimated from its last poses
safety:                     # the same command filter in simulation and on the robots
  pose_timeout: 0.2             # s without a VICON pose -> fault
  max_pose_speed: 3.0           # m/s; a faster jump -> fault
  max_linear_acceleration: 1.0  # m/s^2
  max_angular_acceleration: 2.0 # rad/s^2
  watchdog_periods: 3           # control periods without a tick -> zeros
plant:
  host: 192.168.131.1 # the machine running rosbridge_server (port 9090)
  port: 9090
  agents:
    - {name: R1, vicon_topic: /vicon/jackal1/jackal1, cmd_vel_topic: /j100_0001/cmd_vel}
    - {name: R2, vicon_topic: /vicon/jackal2/jackal2, cmd_vel_topic: /j100_0002/cmd_vel}
    - {name: H, vicon_topic: /vicon/helmet/helmet}
  log: run.mcap                   # in the run's output directory
