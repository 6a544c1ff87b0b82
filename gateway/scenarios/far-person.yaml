# A very high mount (7 m): one person covers about 0.4 % of the frame (~80 px); walks in, stands still for
# 20 s, walks out diagonally.
name: far-person
description: Very high mount (7 m), a person of about 0.4 % of the frame (80 px) walks in, stands, walks out.
duration_s: 90
mounting_height_m: 7.0
people:
  - name: walker
    path:
      - {t: 30, x: 170, y: 30}
      - {t: 45, x: 70, y: 55}
      - {t: 65, x: 70, y: 55}
      - {t: 80, x: -12, y: 125}
