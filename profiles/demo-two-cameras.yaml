# Demo: two simulated Lepton 3.5 cameras over one floor, two cells (issue #15; `make run PROFILE=this file`).
# Floor scene two_camera_walk (gateway/sources/multiview.py): camera left looks down on the floor point
# (1.5, 1.2) m, camera right on (3.0, 1.2) m, both 3 m up, 160x120, 57 degrees: each sees 3.26 x 2.44 m and
# the views overlap by 1.76 m. A person walks in from the left through a loading station, into the robot's
# zone, stands there while the robot's panel hides them from camera left (camera right still sees them),
# and walks out on the right. Zones are floor rectangles drawn on each camera's image (its pixels):
#   robot    floor x 2.2..3.4, y 0.4..2.0 m   seen by both cameras: OR'ed (either camera seeing it trips)
#   approach floor x 1.8..4.0, y 0.1..2.3 m   seen by both cameras: redundant (unknown only when both fail)
#   station  floor x 0.0..0.9, y 0.3..2.1 m   seen by camera left only: cell loading
name: demo-two-cameras
description: Two synthetic cameras over one floor; a robot cell watched by both, a loading station by one
cameras:
  - name: left
    source:
      kind: floor
      floor: {scene: two_camera_walk, camera: left}
    detector:
      kind: presence
    zones:
      - {name: robot, role: protective, rect: [114, 21, 160, 99]}
      - {name: approach, role: warning, rect: [95, 6, 160, 114]}
      - {name: station, role: protective, rect: [6, 16, 51, 104]}
    frame_timeout_s: 0.5
  - name: right
    source:
      kind: floor
      floor: {scene: two_camera_walk, camera: right}
    detector:
      kind: presence
    zones:
      - {name: robot, role: protective, rect: [41, 21, 100, 99]}
      - {name: approach, role: warning, rect: [21, 6, 129, 114]}
    frame_timeout_s: 0.5
cells:
  - name: robot-cell
    restart: auto
    clear_time_s: 1.0
    modbus_unit_id: 1
    canopen_node_id: 32
    zone_sets:
      - name: main
        zones:
          - name: robot
            cameras: [{camera: left, zone: robot}, {camera: right, zone: robot}]
          - name: approach
            cameras: [{camera: left, zone: approach}, {camera: right, zone: approach}]
            redundant: true
  - name: loading
    restart: auto
    clear_time_s: 1.0
    modbus_unit_id: 2
    canopen_node_id: 33
    zone_sets:
      - name: main
        zones:
          - name: station
            cameras: [{camera: left, zone: station}]
modbus:
  host: 127.0.0.1
  port: 5020
canopen:
  enabled: true
  interface: virtual
  channel: vcan0
web:
  host: 127.0.0.1
  port: 8080
logging:
  event_log: events-two-cameras.jsonl
