# promtool test rules docker/prometheus/rules-test.yml  (run by tests/test_prometheus_rules.py)
rule_files:
  - rules/thermal-gateway.yml
evaluation_interval: 5s
tests:
  - interval: 5s
    input_series:
      - series: 'up{job="thermal-gateway", instance="gateway-a:8080"}'
        values: "1x12 0x24"
      - series: 'up{job="thermal-gateway", instance="gateway-b:8080"}'
        values: "1x36"
      # gateway-b has two cells and two cameras (issue 15): one of each goes bad, the others stay fine
      - series: 'thermal_gateway_cell_fault_bits{job="thermal-gateway", instance="gateway-b:8080", cell="weld"}'
        values: "0x6 512x90"
      - series: 'thermal_gateway_cell_fault_bits{job="thermal-gateway", instance="gateway-b:8080", cell="press"}'
        values: "0x96"
      - series: 'thermal_gateway_camera_fps{job="thermal-gateway", instance="gateway-b:8080", camera="south"}'
        values: "8.7x6 3x30"
      - series: 'thermal_gateway_camera_fps{job="thermal-gateway", instance="gateway-b:8080", camera="north"}'
        values: "8.7x36"
    alert_rule_test:
      - eval_time: 20s
        alertname: ThermalGatewayDown
        exp_alerts: []
      - eval_time: 2m
        alertname: ThermalGatewayDown
        exp_alerts:
          - exp_labels: {severity: critical, job: thermal-gateway, instance: "gateway-a:8080"}
            exp_annotations:
              summary: "gateway gateway-a:8080 does not answer /metrics"
              description: "No scrape for 30 s. The PLC sees the same gateway as a stuck counter and must already be in STOP."
      - eval_time: 2m
        alertname: ThermalGatewayFrameRateLow
        exp_alerts:
          - exp_labels: {severity: warning, job: thermal-gateway, instance: "gateway-b:8080", camera: south}
            exp_annotations:
              summary: "camera south of gateway-b:8080 delivers 3.0 frames/s (Lepton: 8.7)"
              description: "A slow camera stream or a busy CPU; the safety timing (frame_timeout_s) may trip next."
      - eval_time: 4m
        alertname: ThermalGatewayCellInFault
        exp_alerts: []
      - eval_time: 7m
        alertname: ThermalGatewayCellInFault
        exp_alerts:
          - exp_labels: {severity: warning, job: thermal-gateway, instance: "gateway-b:8080", cell: weld}
            exp_annotations:
              summary: "cell weld of gateway-b:8080 in fault for more than 5 minutes (fault bits 512)"
              description: "The cell is held in STOP by a fault; its names are in /status and the cell's MQTT state."
