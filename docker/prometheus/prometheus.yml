# Prometheus for a plant of thermal gateways (docker/compose.plant.yaml; docs/plant.md).
# Every gateway's /metrics is scraped; with fifty gateways put the targets in a file (file_sd_configs below)
# that the plant's inventory writes, one entry per gateway. Alert rules: rules/thermal-gateway.yml.
global:
  scrape_interval: 5s
  evaluation_interval: 5s
  external_labels:
    site: demo

rule_files:
  - rules/*.yml

scrape_configs:
  - job_name: thermal-gateway
    metrics_path: /metrics
    scrape_timeout: 4s
    # /metrics off loopback needs the gateway's access token (docs/web.md); the same secret file as the gateways
    authorization:
      type: Bearer
      credentials_file: /run/secrets/web_token
    static_configs:
      - targets: ["gateway-a:8080", "gateway-b:8080"]
        labels:
          line: demo
    # for a fleet: a JSON/YAML list of {targets: [...], labels: {line: ...}}, re-read on change (no `cell`
    # or `camera` target label: /metrics labels its series by cell and camera itself)
    file_sd_configs:
      - files: ["targets/*.yml"]
        refresh_interval: 1m
