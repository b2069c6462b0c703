# Beyond the paper (issue 14): two alliances whose routes cross head-on. Alliance A serves
# objective A to the east and returns west to the regroup point; the cruise group, sent west
# first, is called back east to objective B when it activates, so the two meet nose to nose
# on one line: the leaders (2 and 5) fly exactly along north = 0 to goals on it. Multirotors.
# Measured (docs/obstacles.md): with the escape off the separation guard pushes the two
# leaders apart along the line of centres, as a plain repulsion does, and they stop facing
# each other 20 m apart (a saddle of the field: only rounding noise ends it, after 24-30 s);
# ours dodges sideways and they pass at speed. The stall detector's window is 20 s here
# (45 s by default) to record a stop that short.
name: obstacles_head_on
description: six multirotors in two alliances meeting head-on
seed: 14

origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}

fleet:
  - {sysid: 1, start_m: [-100, 100], kind: multirotor}
  - {sysid: 2, start_m: [0, 100], kind: multirotor}
  - {sysid: 3, start_m: [100, 100], kind: multirotor}
  - {sysid: 4, start_m: [-100, -100], kind: multirotor}
  - {sysid: 5, start_m: [0, -100], kind: multirotor}
  - {sysid: 6, start_m: [100, -100], kind: multirotor}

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
  heading_deg: 270
  formation: {shape: grid, spacing_m: 100, heading_deg: 270}

objectives:
  - name: A
    position_m: [0, 3000]
    required_uavs: 3
    activation_time_s: 0
    zone_radius_m: 300
    task: {kind: hold, duration_s: 30}
    formation: {shape: line, spacing_m: 80}
  - name: B
    position_m: [0, 5000]
    required_uavs: 3
    activation_time_s: 120
    zone_radius_m: 300
    task: {kind: hold, duration_s: 30}
    formation: {shape: line, spacing_m: 80}

regroup:
  position_m: [0, -4000]
  radius_m: 400
  formation: {shape: grid, spacing_m: 100, heading_deg: 270}
  settle_time_s: 30
  formation_tolerance_m: 3.0

avoidance: {stall_time_s: 20, stall_progress_m: 20}

max_time_s: 1800
