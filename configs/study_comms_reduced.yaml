# configs/study_comms.yaml on a reduced grid, the one docs/studies.md reports (the full grid
# did not fit the time we had on a shared 2-core machine): loss 0 / 20 / 40 %, latency
# 0 / 0.1 / 0.25 / 0.5 / 1 s, 3 mission seeds x 2 fault draws per cell (90 trials).
name: comms-reduced
mission: paper_drones2022.yaml
seeds: [2022, 2023, 2024]
trials: 2
axes:
  loss: [0.0, 0.2, 0.4]
  latency_s: [0.0, 0.1, 0.25, 0.5, 1.0]
