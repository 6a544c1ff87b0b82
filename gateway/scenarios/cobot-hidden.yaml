# The cobot cell with a slow 10 s cycle (move and hold): after 40 s empty a person walks in and stands in
# the robot's swept area, so that the arm passes over them and hides part of them (the truth counts only
# the body pixels the arm leaves visible), for 35 s; then leaves.
name: cobot-hidden
description: Robot (10 s move-and-hold cycle) passing over a person standing in its reach, hiding part of them.
duration_s: 100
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
    period_s: 10.0
    motion: dwell
people:
  - name: operator
    path:
      - {t: 40, x: 40, y: -25}
      - {t: 44, x: 58, y: 50}
      - {t: 80, x: 58, y: 50}
      - {t: 84, x: 40, y: -25}
