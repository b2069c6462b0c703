# The paper's open question (issue 13): how much link loss and delay does the alliance
# algorithm tolerate? The reference mission (docs/algorithm.md §10) flown with the link faults
# of docs/algorithm.md §11.1: every neighbour state and every setpoint lost with probability
# `loss`, the rest delayed by `latency_s` (rounded up to whole control periods, 0.1 s here).
# 5 x 5 cells, 1 mission seed (the seeds give this mission the same partition) x 3 fault
# draws each: 75 trials, sized for a 2-core machine (about 5 minutes).
# Run: gcs-alliance study configs/study_comms.yaml (results: docs/studies.md).
name: comms
mission: paper_drones2022.yaml
seeds: [2022]
trials: 3
axes:
  loss: [0.0, 0.1, 0.2, 0.3, 0.4]
  latency_s: [0.0, 0.1, 0.2, 0.3, 0.5]
