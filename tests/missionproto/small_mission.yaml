# A small multirotor mission for the mission-protocol tests: five vehicles, two objectives a
# few hundred metres away, a fence, a rally point and the GCS-loss failsafe.
name: missionproto_small
seed: 5
origin: {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0}
fleet:
  - {sysid: 1, start_m: [0, 0], kind: multirotor}
  - {sysid: 2, start_m: [0, 30], kind: multirotor}
  - {sysid: 3, start_m: [0, 60], kind: multirotor}
  - {sysid: 4, start_m: [30, 0], kind: multirotor}
  - {sysid: 5, start_m: [30, 30], kind: multirotor}
flight: {altitude_m: 30, on_done: land}
cruise:
  heading_deg: 45
  formation: {shape: line, spacing_m: 30}
objectives:
  - name: A
    position_m: [300, 80]
    required_uavs: 3
    detection_radius_m: 200
    zone_radius_m: 120
    task: {kind: orbit, orbit_radius_m: 40, duration_s: 8}
    formation: {shape: line, spacing_m: 30}
  - name: B
    position_m: [80, 300]
    required_uavs: 2
    detection_radius_m: 200
    zone_radius_m: 120
    task: {kind: orbit, orbit_radius_m: 40, duration_s: 8}
    formation: {shape: line, spacing_m: 30}
regroup:
  position_m: [350, 350]
  radius_m: 100
  formation: {shape: line, spacing_m: 30}
geofence:
  polygon_m: [[-100, -100], [-100, 600], [600, 600], [600, -100]]
  max_altitude_m: 150
rally: [[0, 0], [350, 350]]
failsafe: {on_gcs_loss: continue_mission, timeout_s: 3}
