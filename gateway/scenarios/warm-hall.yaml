# A hall at 30 °C: clothing and skin are only about 40 % as far above the scene as in a 22 °C cell
# (clothing +2.8 K, head +4.6 K instead of +7 K and +11.5 K). A person walks in, stands, sits, leaves.
name: warm-hall
description: 30 °C hall - a person only 40 % as warm above the scene as usual walks, stands, sits, leaves.
duration_s: 90
ambient_c: 30.0
people:
  - name: operator
    clothing_c: 32.8
    skin_c: 34.6
    path:
      - {t: 30, x: -25, y: 60}
      - {t: 36, x: 80, y: 60}
      - {t: 50, x: 80, y: 60}
      - {t: 51, x: 80, y: 60, pose: sit}
      - {t: 70, x: 80, y: 60, pose: stand}
      - {t: 80, x: 185, y: 70}
