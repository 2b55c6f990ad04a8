# A nearly symmetric 3-robot crossing: all three reach the middle at about the same time.
# The baseline game (straight-line references) deadlocks here: the robots stop in a triangle
# around the centre, the congested local equilibrium the paper describes.
agents:
  - name: R1
    start: [-3.0, -0.2, 0.0]
    goal: [3.0, 0.3]
  - name: R2
    start: [1.5, -2.7, 2.0]
    goal: [-1.4, 2.6]
  - name: R3
    start: [1.6, 2.6, -2.1]
    goal: [-1.5, -2.7]
