# The cell of cobot-empty, nobody in view; at 60 s someone knocks the camera: the image moves by 4 px right
# and 2 px down. A taught cell model no longer matches: the detector reports a scene shift (a fault).
name: cobot-camera-move
description: Robot sweeping, nobody in view; the camera is knocked at 60 s (the image moves 4 px, 2 px).
duration_s: 90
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
events:
  - {t: 60, kind: camera_move, dx: 4, dy: 2}
