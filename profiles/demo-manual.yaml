# Demo with the restart interlock and the PLC life-sign watchdog: `make run PROFILE=profiles/demo-manual.yaml`.
# The same simulated cobot cell as demo.yaml, but as a cell is usually commissioned:
# - restart: manual -- after the protective zone was occupied (or a fault), the state stays STOP with
#   "waiting for reset" (register 5 bit 0) until the PLC writes a rising edge to coil 0;
# - plc_watchdog_s: 2.0 -- the PLC must change holding register 0 at least every 2 s, else fault
#   plc_lifesign_lost (STOP). Until something writes it, the gateway stays in STOP: that is the point.
# Try it from a shell (docs/modbus.md, README "Trying the interlock"):
#   i=0; while true; do i=$(( (i + 1) % 65536 )); \
#     mbpoll -m tcp -a 1 -0 -t 4 -r 0 -1 -p 5020 127.0.0.1 $i >/dev/null; sleep 0.5; done &   # life-sign
#   mbpoll -m tcp -a 1 -0 -t 0 -r 0 -1 -p 5020 127.0.0.1 0   # coil 0 to 0 ...
#   mbpoll -m tcp -a 1 -0 -t 0 -r 0 -1 -p 5020 127.0.0.1 1   # ... then 1: the reset (rising edge)
name: demo-manual
description: Simulated cobot cell with manual restart (reset on coil 0) and the PLC life-sign watchdog
source:
  kind: synthetic
  synthetic:
    scenario: demo
    fps: 8.7
    seed: 1
detector:
  kind: presence
zones:
  - name: robot
    role: protective
    rect: [95, 35, 145, 95]
  - name: approach
    role: warning
    polygon: [[70, 15], [158, 15], [158, 115], [70, 115]]
  - name: workbench
    role: monitor
    rect: [2, 10, 45, 110]
fences:
  - name: cell-entry
    line: [[60, 0], [60, 120]]
safety:
  restart: manual
  clear_time_s: 1.0
  frame_timeout_s: 0.5
  plc_watchdog_s: 2.0
modbus:
  host: 127.0.0.1
  port: 5020
  write_allow: ["127.0.0.1/32"]
canopen:
  enabled: false
web:
  host: 127.0.0.1
  port: 8080
logging:
  event_log: events-manual.jsonl
