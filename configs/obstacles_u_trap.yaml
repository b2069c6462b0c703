# Beyond the paper (issue 14): a U-shaped no-fly zone between the fleet and its objective.
# The cup opens toward the fleet, so the straight line to the objective ends in the pocket,
# where the attraction to the objective and the repulsion of the walls balance: the
# artificial potential field's local minimum. With avoidance.escape false (the paper's law
# with repulsion and guard only) the leader stalls in the pocket; with the escape it flies
# the sub-goals around the U's arm (docs/obstacles.md).
name: obstacles_u_trap
description: four UAVs, one objective behind a U-shaped no-fly zone opening toward them
seed: 14

origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}

fleet:
  - {sysid: 1, start_m: [0, -150]}
  - {sysid: 2, start_m: [0, -50]}
  - {sysid: 3, start_m: [0, 50]}
  - {sysid: 4, start_m: [0, 150]}

parameters:
  d_wing_m: 6.0
  d_expect_m: 290.0
  v_min_mps: 11.111
  v_max_mps: 16.667
  u_max_mps2: 1.5
  cruise_speed_mps: 12.5

control: {rate_hz: 10}
flight: {altitude_m: 100, on_done: hold}

cruise:
  heading_deg: 0
  formation: {shape: line, spacing_m: 100, heading_deg: 0}

objectives:
  - name: T
    position_m: [3600, 0]
    required_uavs: 4
    activation_time_s: 0
    zone_radius_m: 400
    task: {kind: orbit, orbit_radius_m: 300, duration_s: 60}
    formation: {shape: line, spacing_m: 80}

regroup:
  position_m: [5000, 0]
  radius_m: 600
  formation: {shape: line, spacing_m: 100, heading_deg: 0}
  settle_time_s: 30
  formation_tolerance_m: 3.0

obstacles:
  - name: U
    margin_m: 30
    # the cup: 1000 m wide inside, 800 m deep, its bottom toward the objective
    polygon_m: [[1200, -650], [2200, -650], [2200, 650], [1200, 650], [1200, 500],
                [2050, 500], [2050, -500], [1200, -500]]

avoidance: {escape: true}

max_time_s: 1500
