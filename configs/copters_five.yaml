# The multirotor reference mission (issue 10, item 6): the paper's scenario (configs/
# paper_drones2022.yaml) scaled to five multirotors at copter speeds and distances. A V flies
# north-east, splits into two alliances (3 and 2 copters) for two objectives a few hundred
# metres out, each alliance hovers in its task zone (`hold`), they regroup and end in a
# zigzag, then hover where they are (`on_done: hold`). Positions are [north, east] metres
# about the origin (ArduPilot's default SITL home, Canberra Model Aircraft Club).
name: copters_five
description: five multirotors, two objectives with hold tasks, regroup into a zigzag
seed: 2022

origin: {lat_deg: -35.363262, lon_deg: 149.165237, alt_m: 584.0}

fleet:
  - {sysid: 1, start_m: [0, 0], kind: multirotor}
  - {sysid: 2, start_m: [0, 15], kind: multirotor}
  - {sysid: 3, start_m: [0, 30], kind: multirotor}
  - {sysid: 4, start_m: [15, 0], kind: multirotor}
  - {sysid: 5, start_m: [30, 0], kind: multirotor}

parameters:
  d_wing_m: 1.0          # a 1 m multirotor
  d_safe_m: 10.0         # the guard's distance: two GPS errors of a few metres and a frame
  d_expect_m: 60.0       # eq. (5): >= 1 + 8^2/2 + 2*8*1 = 49 m
  lambda_c: 1.2
  v_min_mps: 2.0
  v_max_mps: 8.0
  u_max_mps2: 2.0
  cruise_speed_mps: 5.0
  dt_s: 1.0
  a_potential: 5.0
  b_repulsion: 4.0
  alpha: 6.0
  beta: 5.0
  h: 0.2
  lambda_1: 0.5
  lambda_2: 5.0
  k_v: 1.0
  k_0: 0.1

control: {rate_hz: 10}
flight: {altitude_m: 30, on_done: hold}

cruise:
  heading_deg: 45
  formation: {shape: v, spacing_m: 15, heading_deg: 45, arm_angle_deg: 45}

objectives:
  - name: A
    position_m: [300, 180]
    required_uavs: 3
    detection_radius_m: 150
    zone_radius_m: 40
    task: {kind: hold, duration_s: 30}
    formation: {shape: line, spacing_m: 12}
  - name: B
    position_m: [180, 300]
    required_uavs: 2
    detection_radius_m: 150
    zone_radius_m: 40
    task: {kind: hold, duration_s: 30}
    formation: {shape: line, spacing_m: 12}

regroup:
  position_m: [500, 500]
  radius_m: 60
  formation: {shape: zigzag, spacing_m: 15, heading_deg: 45}
  settle_time_s: 20
  formation_tolerance_m: 2.0

max_time_s: 900
