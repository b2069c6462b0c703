# expect: objectives[0].position_m: [3600, 0] enters no-fly zone obstacles[2] (tower) grown by its margin_m (30 m)
# Beyond the paper (issue 14): a corridor narrower than the formation. A wall of no-fly zones
# lies across the way to the objective with one gap, off the straight line, 300 m wide
# (260 m between the zones grown by their margins) while the fleet flies abreast over 300 m.
# The straight line ends at the wall, a local minimum of the potential field: with the
# paper's law the leader stalls there; with the escape it flies the sub-goals through the gap
# and the formation squeezes through behind it (docs/obstacles.md).
name: obstacles_corridor
description: four UAVs abreast, a wall with one gap narrower than their formation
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
    formation: {shape: line, spacing_m: 100}

regroup:
  position_m: [5000, 0]
  radius_m: 600
  formation: {shape: line, spacing_m: 100, heading_deg: 0}
  settle_time_s: 30
  formation_tolerance_m: 3.0

obstacles:
  - name: wall_west
    margin_m: 20
    polygon_m: [[1500, -2500], [1700, -2500], [1700, 1500], [1500, 1500]]
  - name: wall_east
    margin_m: 20
    polygon_m: [[1500, 1800], [1700, 1800], [1700, 4500], [1500, 4500]]

  - name: tower
    margin_m: 30
    center_m: [3650, 0]
    radius_m: 100

max_time_s: 1500
