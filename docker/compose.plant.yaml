# Plant demo: one Mosquitto broker, one Prometheus and two simulated gateways reporting to both
# (docs/plant.md). Every port is published on the host's loopback only.
#   sudo install -m 0600 -o 10001 /dev/null docker/web-token
#   openssl rand -hex 16 | sudo tee docker/web-token >/dev/null
#   docker compose -f docker/compose.plant.yaml up --build
#   thermal-gateway fleet --port 1883                      # every gateway and cell, live
#   open http://127.0.0.1:9090/alerts                      # Prometheus alerts (docker/prometheus/rules)
# The demo broker allows anonymous clients on its internal network; a plant broker uses TLS and a password
# file (docs/plant.md, "Broker"). OPC UA: gateway-a on opc.tcp://127.0.0.1:4840 (Basic256Sha256 and
# Aes256Sha256RsaPss; policy None is refused off loopback).
x-gateway: &gateway
  build:
    context: ..
    dockerfile: docker/Dockerfile
    args:
      EXTRAS: plant   # OPC UA and MQTT are the plant extra (the default image has neither)
  image: thermal-gateway:0.1.0-plant
  restart: unless-stopped
  environment:
    THERMAL_GATEWAY_PROFILE: /etc/thermal-gateway/profiles/demo.yaml
  depends_on:
    - mosquitto
  secrets:
    - source: web_token
      target: web_token
      uid: "10001"
      mode: 0400
  cap_drop:
    - ALL
  security_opt:
    - no-new-privileges:true
  stop_grace_period: 5s

services:
  mosquitto:
    image: eclipse-mosquitto:2
    restart: unless-stopped
    command: ["mosquitto", "-c", "/mosquitto-no-auth.conf"]
    ports:
      - "127.0.0.1:1883:1883"

  prometheus:
    image: prom/prometheus:v2.53.0
    restart: unless-stopped
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.retention.time=15d
    volumes:
      - ./prometheus:/etc/prometheus:ro
    secrets:
      - source: web_token
        target: web_token
        mode: 0444
    ports:
      - "127.0.0.1:9090:9090"
    depends_on:
      - gateway-a
      - gateway-b

  gateway-a:
    <<: *gateway
    command:
      - --set=modbus.host=0.0.0.0
      - --set=web.host=0.0.0.0
      - --set=web.token_file=/run/secrets/web_token
      - "--set=web.allowed_hosts=[gateway-a]"
      - --set=logging.event_log=/var/lib/thermal-gateway/events.jsonl
      - --set=data_dir=/var/lib/thermal-gateway
      - --set=mqtt.enabled=true
      - --set=mqtt.host=mosquitto
      - --set=mqtt.gateway_id=gateway-a
      - --set=opcua.enabled=true
      - --set=opcua.host=0.0.0.0
    ports:
      - "127.0.0.1:5020:5020"
      - "127.0.0.1:8080:8080"
      - "127.0.0.1:4840:4840"
    volumes:
      - gateway-a-data:/var/lib/thermal-gateway

  gateway-b:
    <<: *gateway
    command:
      - --set=modbus.host=0.0.0.0
      - --set=web.host=0.0.0.0
      - --set=web.token_file=/run/secrets/web_token
      - "--set=web.allowed_hosts=[gateway-b]"
      - --set=logging.event_log=/var/lib/thermal-gateway/events.jsonl
      - --set=data_dir=/var/lib/thermal-gateway
      - --set=mqtt.enabled=true
      - --set=mqtt.host=mosquitto
      - --set=mqtt.gateway_id=gateway-b
      - --set=source.synthetic.seed=2
    ports:
      - "127.0.0.1:5021:5020"
      - "127.0.0.1:8081:8080"
    volumes:
      - gateway-b-data:/var/lib/thermal-gateway

volumes:
  gateway-a-data:
  gateway-b-data:
secrets:
  web_token:
    file: ${THERMAL_GATEWAY_TOKEN_FILE:-./web-token}
