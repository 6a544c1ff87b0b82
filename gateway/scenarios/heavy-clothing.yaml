# Heavy clothing (a padded jacket and a hood): a third of the usual contrast to a 22 °C scene (clothing
# +2.3 K, hood +3.8 K). A person walks in, stands still, walks out; a second one crosses.
name: heavy-clothing
description: Heavy clothing - a person at a third of the usual contrast walks in, stands, leaves; another crosses.
duration_s: 90
ambient_c: 22.0
people:
  - name: jacket
    clothing_c: 24.3
    skin_c: 25.8
    path:
      - {t: 30, x: 80, y: -30}
      - {t: 36, x: 80, y: 60}
      - {t: 56, x: 80, y: 60}
      - {t: 62, x: 185, y: 60}
  - name: hood
    clothing_c: 24.3
    skin_c: 25.8
    path:
      - {t: 66, x: -25, y: 90}
      - {t: 80, x: 185, y: 20}
