# expect: reclaim.after_s: must be a number, got 'soon'
name: paper_drones2022
description: Drones 2022 6 431, section 5 - five UAVs, two objectives, regroup into a zigzag
seed: 2022

origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}

fleet:
  - {sysid: 1, start_m: [0, 0]}
  - {sysid: 2, start_m: [0, 100]}
  - {sysid: 3, start_m: [0, 200]}
  - {sysid: 4, start_m: [100, 0]}
  - {sysid: 5, start_m: [200, 0]}

parameters:            # Table 1, in SI units (docs/algorithm.md §2 and §10)
  d_wing_m: 6.0
  d_expect_m: 290.0
  lambda_c: 1.2
  v_min_mps: 11.111    # 40 km/h
  v_max_mps: 16.667    # 60 km/h
  u_max_mps2: 1.5      # not in the paper; eq. (5) needs >= 1.11
  cruise_speed_mps: 12.5   # 45 km/h, where the paper's speeds converge
  dt_s: 1.0
  a_potential: 5.0
  b_repulsion: 4.0
  alpha: 6.0
  beta: 5.0
  h: 0.2
  lambda_1: 0.5        # docs/algorithm.md §8: the paper's 5 is underdamped in SI units
  lambda_2: 5.0
  k_v: 1.0
  k_0: 0.1

control: {rate_hz: 10}
flight: {altitude_m: 100, on_done: hold}

cruise:
  heading_deg: 45
  formation: {shape: v, spacing_m: 100, heading_deg: 45, arm_angle_deg: 45}

objectives:
  - name: A
    position_m: [3000, 1800]
    required_uavs: 3
    detection_radius_m: 1500
    zone_radius_m: 400
    task: {kind: orbit, orbit_radius_m: 300, duration_s: 60}
    formation: {shape: line, spacing_m: 80}
  - name: B
    position_m: [1800, 2950]
    required_uavs: 2
    detection_radius_m: 1500
    zone_radius_m: 400
    task: {kind: orbit, orbit_radius_m: 300, duration_s: 60}
    formation: {shape: line, spacing_m: 80}

regroup:
  position_m: [5500, 5500]
  radius_m: 600
  formation: {shape: zigzag, spacing_m: 100, heading_deg: 45}
  settle_time_s: 60
  formation_tolerance_m: 2.0

max_time_s: 2000
reclaim: {modes: [LOITER], after_s: soon}
