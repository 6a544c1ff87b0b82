# Two cameras over one floor and two cells (issue #15), for the page tests: camera left watches cell-a's
# robot and approach, camera right watches cell-a's robot too (the two views overlap) and cell-b's bench.
name: web-two-cameras
cameras:
  - name: left
    source: {kind: floor, floor: {scene: two_camera_walk, camera: left}}
    zones:
      - {name: robot, role: protective, rect: [95, 35, 160, 95]}
      - {name: approach, role: warning, rect: [40, 20, 95, 110]}
    fences:
      - {name: entry, line: [[30, 0], [30, 120]]}
  - name: right
    source: {kind: floor, floor: {scene: two_camera_walk, camera: right}}
    zones:
      - {name: robot, role: protective, rect: [0, 35, 60, 95]}
      - {name: bench, role: protective, rect: [100, 20, 150, 100]}
cells:
  - name: cell-a
    zone_sets:
      - name: main
        zones:
          - name: robot
            cameras: [{camera: left, zone: robot}, {camera: right, zone: robot}]
          - name: approach
            cameras: [{camera: left, zone: approach}]
  - name: cell-b
    restart: manual
    zone_sets:
      - name: main
        zones:
          - name: bench
            cameras: [{camera: right, zone: bench}]
