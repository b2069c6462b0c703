# A small, quick mission for the study tests: three UAVs, one objective for two of them,
# a short task, regroup nearby (about 1000 control steps at 5 Hz).
name: tiny
seed: 7
origin: {lat_deg: 47.0, lon_deg: 8.0}
fleet:
  - {sysid: 1, start_m: [0, 0]}
  - {sysid: 2, start_m: [0, 100]}
  - {sysid: 3, start_m: [100, 0]}
control: {rate_hz: 5}
cruise:
  heading_deg: 45
  formation: {shape: v, spacing_m: 100, heading_deg: 45, arm_angle_deg: 45}
objectives:
  - name: A
    position_m: [900, 700]
    required_uavs: 2
    activation_time_s: 5
    zone_radius_m: 350
    task: {kind: orbit, orbit_radius_m: 250, duration_s: 10}
    formation: {shape: line, spacing_m: 80}
regroup:
  position_m: [1500, 1500]
  radius_m: 400
  formation: {shape: line, spacing_m: 100, heading_deg: 45}
  settle_time_s: 10
  formation_tolerance_m: 5.0
  max_final_time_s: 120
max_time_s: 600
