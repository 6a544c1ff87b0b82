# A high mount (5 m): one person covers about 1 % of the frame (~200 px) and walks across, stops, and walks
# out; a cat-free empty start of 30 s.
name: small-person
description: High mount (5 m), a person of about 1 % of the frame (200 px) walks across, stands, walks out.
duration_s: 80
mounting_height_m: 5.0
people:
  - name: walker
    path:
      - {t: 30, x: -15, y: 50}
      - {t: 42, x: 80, y: 60}
      - {t: 55, x: 80, y: 60}
      - {t: 70, x: 175, y: 75}
