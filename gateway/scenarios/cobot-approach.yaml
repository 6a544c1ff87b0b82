# The cobot cell of cobot-empty with a 4 s cycle: 40 s empty (the teach-in span and more), then a person
# walks in, approaches the robot and stands next to its reach (beside the swept area) for 30 s, leaves,
# comes back and works next to the conveyor.
name: cobot-approach
description: Robot sweeping (4 s cycle); a person approaches and stands next to the robot, leaves, returns.
duration_s: 120
ambient_c: 22.0
equipment:
  - {name: cabinet, kind: machine, rect: [2, 2, 30, 16], temp_c: 26.0}
robots:
  - name: cobot
    base: [105, 62]
    links:
      - {length: 30, width: 8, angle_deg: 180, swing_deg: 60, delta_k: 6.0}
      - {length: 22, width: 6, angle_deg: 0, swing_deg: 45, phase_deg: 90, delta_k: 6.0}
    wrist_delta_k: 12.0
    period_s: 4.0
    jitter_s: 0.1
conveyors:
  - {name: belt, rect: [146, 0, 158, 120], direction: "+y", speed_px_s: 10, spacing: 32, part_size: [8, 7], part_delta_k: 45}
people:
  - name: operator
    path:
      - {t: 40, x: -25, y: 40}
      - {t: 44, x: 30, y: 30}
      - {t: 47, x: 62, y: 22}
      - {t: 77, x: 62, y: 22}
      - {t: 80, x: 30, y: 40}
      - {t: 83, x: -25, y: 50}
  - name: returning
    path:
      - {t: 92, x: 60, y: 140}
      - {t: 96, x: 70, y: 90}
      - {t: 112, x: 70, y: 90}
      - {t: 116, x: 60, y: 140}
