# A cobot cell with nobody in view: the robot arm (links +6 K, wrist motor +12 K) sweeps with a 6 s cycle,
# a conveyor beside it (out of its reach) carries hot parts (+45 K), a control cabinet is warm. The truth has nobody throughout.
# Teach on the first 30 s (eval --teach-frames 261); a detector that does not know the cell sees the arm.
name: cobot-empty
description: Robot arm sweeping (6 s cycle, warm wrist) and hot parts on a conveyor; nobody in view.
duration_s: 120
ambient_c: 22.0
equipment:
  - {name: cabinet, kind: machine, rect: [2, 2, 30, 16], temp_c: 26.0}
  - {name: bench, kind: object, rect: [4, 90, 40, 116], temp_c: 23.0}
robots:
  - name: cobot
    base: [105, 62]
    links:
      - {length: 30, width: 8, angle_deg: 180, swing_deg: 60, delta_k: 6.0}
      - {length: 22, width: 6, angle_deg: 0, swing_deg: 45, phase_deg: 90, delta_k: 6.0}
    wrist_delta_k: 12.0
    period_s: 6.0
conveyors:
  - {name: belt, rect: [146, 0, 158, 120], direction: "+y", speed_px_s: 10, spacing: 32, part_size: [8, 7], part_delta_k: 45}
