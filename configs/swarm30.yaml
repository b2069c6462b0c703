# A larger mission: 30 fixed-wing UAVs in a 6 x 5 grid, four objectives needing 8, 7, 6
# and 5 UAVs (the 4 spare UAVs keep the cruise formation, then regroup), a final wedge.
name: swarm30
description: 30 UAVs, 4 objectives, regroup into a wedge
seed: 30

origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}

fleet:
  - {sysid: 1, start_m: [0, -250]}
  - {sysid: 2, start_m: [0, -150]}
  - {sysid: 3, start_m: [0, -50]}
  - {sysid: 4, start_m: [0, 50]}
  - {sysid: 5, start_m: [0, 150]}
  - {sysid: 6, start_m: [0, 250]}
  - {sysid: 7, start_m: [-100, -250]}
  - {sysid: 8, start_m: [-100, -150]}
  - {sysid: 9, start_m: [-100, -50]}
  - {sysid: 10, start_m: [-100, 50]}
  - {sysid: 11, start_m: [-100, 150]}
  - {sysid: 12, start_m: [-100, 250]}
  - {sysid: 13, start_m: [-200, -250]}
  - {sysid: 14, start_m: [-200, -150]}
  - {sysid: 15, start_m: [-200, -50]}
  - {sysid: 16, start_m: [-200, 50]}
  - {sysid: 17, start_m: [-200, 150]}
  - {sysid: 18, start_m: [-200, 250]}
  - {sysid: 19, start_m: [-300, -250]}
  - {sysid: 20, start_m: [-300, -150]}
  - {sysid: 21, start_m: [-300, -50]}
  - {sysid: 22, start_m: [-300, 50]}
  - {sysid: 23, start_m: [-300, 150]}
  - {sysid: 24, start_m: [-300, 250]}
  - {sysid: 25, start_m: [-400, -250]}
  - {sysid: 26, start_m: [-400, -150]}
  - {sysid: 27, start_m: [-400, -50]}
  - {sysid: 28, start_m: [-400, 50]}
  - {sysid: 29, start_m: [-400, 150]}
  - {sysid: 30, start_m: [-400, 250]}

parameters: {lambda_1: 0.5, k_0: 0.1, cruise_speed_mps: 12.5}
control: {rate_hz: 10}
flight: {altitude_m: 120, altitude_step_m: 0}

cruise:
  heading_deg: 0
  formation: {shape: grid, spacing_m: 100}

objectives:
  - {name: north_west, position_m: [3500, -2200], required_uavs: 8, detection_radius_m: 2500, zone_radius_m: 700,
     task: {kind: orbit, orbit_radius_m: 450, duration_s: 60}, formation: {shape: grid, spacing_m: 90}}
  - {name: north_east, position_m: [3800, 1900], required_uavs: 7, detection_radius_m: 2500, zone_radius_m: 700,
     task: {kind: orbit, orbit_radius_m: 450, duration_s: 60}, formation: {shape: grid, spacing_m: 90}}
  - {name: far_west, position_m: [6500, -1500], required_uavs: 6, detection_radius_m: 2500, zone_radius_m: 600,
     task: {kind: orbit, orbit_radius_m: 400, duration_s: 60}, formation: {shape: line, spacing_m: 80}}
  - {name: far_east, position_m: [6800, 1800], required_uavs: 5, detection_radius_m: 2500, zone_radius_m: 600,
     task: {kind: orbit, orbit_radius_m: 400, duration_s: 60}, formation: {shape: line, spacing_m: 80}}

regroup:
  position_m: [9500, 0]
  radius_m: 900
  formation: {shape: wedge, spacing_m: 100, heading_deg: 0}
  settle_time_s: 60
  formation_tolerance_m: 2.0
  max_final_time_s: 900

max_time_s: 3000
