# A tiny multirotor mission for the serial-link tests: three vehicles, one objective 200 m
# away, a short orbit, a quick regroup (about 50 s of vehicle time).
name: serial_small
seed: 7
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
fleet:
  - {sysid: 1, start_m: [0, 0], kind: multirotor}
  - {sysid: 2, start_m: [0, 30], kind: multirotor}
  - {sysid: 3, start_m: [30, 0], kind: multirotor}
control: {rate_hz: 10}
flight: {altitude_m: 20, on_done: hold}
cruise:
  heading_deg: 45
  formation: {shape: line, spacing_m: 30}
objectives:
  - name: A
    position_m: [150, 150]
    required_uavs: 3
    detection_radius_m: 200
    zone_radius_m: 80
    task: {kind: orbit, orbit_radius_m: 30, duration_s: 4}
    formation: {shape: line, spacing_m: 30}
regroup:
  position_m: [250, 250]
  radius_m: 100
  formation: {shape: line, spacing_m: 30}
  settle_time_s: 3
  formation_tolerance_m: 10
  max_final_time_s: 120
max_time_s: 400
