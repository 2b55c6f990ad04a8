# The paper's method as published (RA-L 2026), for side-by-side runs:
#   homogame run --preset paper;  homogame benchmark table1 --preset paper ...
# The homotopy planner sees every other agent as a disk where it is now (not where it will
# be), the game keeps the candidate of lowest Phi_h + lambda (each against its own
# references), Pi_top holds only homotopy candidates (no free candidate), and an agent we
# don't command (scripted, observed only) is a player of the game, with a reference to its
# YAML goal. A tick whose solves all fail replays the last plan or brakes (the paper says
# nothing about it; ours takes NH-ORCA's step instead). A robot standing short of its goal,
# facing away, stays there (ours turns it toward the goal). Nothing past the horizon counts
# (ours: the crossings of four or more robots; it only acts with arrival selection). Every
# other agent has an entry in every H-signature (ours: the 7 nearest, which is all of them
# up to N = 8). A pair already closer than its margin is asked to get back at top speed
# whatever its headings (the paper says nothing about it; ours asks what the unicycles can
# make up). Every stage's coupling rows are in each SQP-RTI QP (ours: a row 0.2 m clear of its
# bound only every third stage, and a coarser tail). A candidate whose class had no plan at the
# last tick starts from its references (ours: from the plan of the nearest class).
planner: {others: snapshot, neighbours: 20}
homotopy: {selection: potential, free_candidate: false, goal_turn: false, conflict_delay: false,
           nearest_warm_start: false}
prediction: {mode: player}
game: {fallback: brake, recovery_ramp: top-speed, rti_row_stride: 1, rti_tail_step: 1}
