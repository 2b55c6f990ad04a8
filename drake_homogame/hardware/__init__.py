"""Real Clearpath Jackals over rosbridge with VICON poses (DESIGN.md section 8).

No Drake systems here: ``messages`` (ROS message dicts), ``safety`` (command filter, pose
checks, fault codes), ``fleet`` (the rosbridge link, fault latch and watchdog), ``rig`` (an
offline rosbridge-compatible server that simulates the robots). The system that replaces a
simulated robot is ``drake_homogame.systems.jackal.JackalInterface``.
"""
