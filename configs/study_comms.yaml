# The paper's open question (issue 13): how much link loss and delay does the alliance
# algorithm tolerate? The reference mission (docs/algorithm.md §10) flown with the link faults
# of docs/algorithm.md §11.1: every neighbour state and every setpoint lost with probability
# `loss`, the rest delayed by `latency_s` (rounded up to whole control periods, 0.1 s here,
# so the latencies are whole periods: a value between two only repeats the upper one).
# 5 x 5 cells x 3 mission seeds x 20 fault draws: 1500 trials, about 2.5 hours of one core
# (on a 2-core machine about 80 minutes; `--max-trials` runs it in parts, each run resumes).
# Run: gcs-alliance study configs/study_comms.yaml (results: docs/studies.md).
name: comms
mission: paper_drones2022.yaml
seeds: [2022, 2023, 2024]
trials: 20
axes:
  loss: [0.0, 0.1, 0.2, 0.3, 0.4]
  latency_s: [0.0, 0.1, 0.2, 0.5, 1.0]
