# A robot that picks from a conveyor of hot parts: the arm (6 s cycle, warm wrist) reaches over the belt,
# whose +45 K parts come every 3.2 s (the two cycles do not repeat together within a 30 s teach-in).
# 40 s empty; then a person walks in from the bottom left and stands next to the belt, beside the robot's
# reach, for 25 s, and leaves.
name: cobot-picking
description: Robot picking from a conveyor of hot parts (6 s and 3.2 s cycles); a person stands next to the belt.
duration_s: 110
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
    period_s: 6.0
    jitter_s: 0.1
conveyors:
  - {name: belt, rect: [40, 100, 160, 112], direction: "+x", speed_px_s: 10, spacing: 32, part_size: [8, 7], part_delta_k: 45}
people:
  - name: operator
    path:
      - {t: 40, x: -25, y: 125}
      - {t: 45, x: 22, y: 92}
      - {t: 70, x: 22, y: 92}
      - {t: 75, x: -25, y: 60}
