# Alert rules for thermal gateways. Checked by `promtool check rules` and unit-tested with
# `promtool test rules docker/prometheus/rules-test.yml` in tests/docker/test_prometheus_rules.py, which also checks
# that every metric used here exists in a gateway's /metrics. Information for maintenance: the protective
# path is the PLC's Modbus/CANopen watchdog, never these alerts (docs/plant.md).
groups:
  - name: thermal-gateway
    rules:
      - alert: ThermalGatewayDown
        expr: up{job="thermal-gateway"} == 0
        for: 30s
        labels:
          severity: critical
        annotations:
          summary: "gateway {{ $labels.instance }} does not answer /metrics"
          description: "No scrape for 30 s. The PLC sees the same gateway as a stuck counter and must already be in STOP."

      # per cell and per camera (issue 15): the labelled series of /metrics (a gateway of today serves one
      # cell and one camera in them); the unlabelled thermal_gateway_fault_bits / _fps are cell 0 / the loop
      - alert: ThermalGatewayCellInFault
        expr: thermal_gateway_cell_fault_bits > 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "cell {{ $labels.cell }} of {{ $labels.instance }} in fault for more than 5 minutes (fault bits {{ $value }})"
          description: "The cell is held in STOP by a fault; its names are in /status and the cell's MQTT state."

      - alert: ThermalGatewayFrameRateLow
        expr: thermal_gateway_camera_fps < 7 and on(instance) up{job="thermal-gateway"} == 1
        for: 1m
        labels:
          severity: warning
        annotations:
          summary: "camera {{ $labels.camera }} of {{ $labels.instance }} delivers {{ $value | printf \"%.1f\" }} frames/s (Lepton: 8.7)"
          description: "A slow camera stream or a busy CPU; the safety timing (frame_timeout_s) may trip next."

      - alert: ThermalGatewayLateTelegrams
        expr: increase(thermal_gateway_late_telegrams_total[5m]) > 0
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} published telegrams later than its safety timing allows"

      - alert: ThermalGatewayEventLogFailing
        expr: thermal_gateway_event_log_ok == 0
        for: 1m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} cannot write its event log"

      - alert: ThermalGatewayMqttEventsDropped
        expr: increase(thermal_gateway_mqtt_events_dropped[15m]) > 0
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} dropped MQTT events (outbox full while the broker was away)"
