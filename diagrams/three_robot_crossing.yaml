# The representative 3-robot crossing (default scenario): three robots about 3 m from the
# centre, each heading to the far side, so that their straight lines meet near the middle.
# Starts are staggered (3.5, 2.9 and 3.5 m from the centre) so the scenario is not perfectly
# symmetric; diagrams/symmetric_crossing.yaml is the symmetric one.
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
