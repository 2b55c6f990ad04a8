# Two robots on parallel lanes 8 m apart, each driving 6 m alone: no interaction. Run with and
# without `--set safety.enabled=false`, it shows what the safety filter's acceleration limit
# alone costs a robot that starts from rest (README, "What the safety filter costs").
agents:
  - name: R1
    start: [-3.0, -4.0, 0.0]
    goal: [3.0, -4.0]
  - name: R2
    start: [-3.0, 4.0, 0.0]
    goal: [3.0, 4.0]
