# Demo: the simulated camera, no hardware. Modbus on 127.0.0.1:5020, web page on 127.0.0.1:8080.
# The page is bound off loopback inside the container, so it needs a token, and the token comes from the
# host as a secret file (never on the command line, where `ps` and `docker inspect` show it):
#   sudo install -m 0600 -o 10001 /dev/null docker/web-token
#   openssl rand -hex 16 | sudo tee docker/web-token >/dev/null
#   docker compose -f docker/compose.demo.yaml up          (podman: see docs/deployment.md)
# Then open http://127.0.0.1:8080/?token=<the token>.
services:
  thermal-gateway-demo:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: thermal-gateway:0.1.0
    restart: unless-stopped
    environment:
      THERMAL_GATEWAY_PROFILE: /etc/thermal-gateway/profiles/demo.yaml
    # Inside the container the servers must listen on all interfaces; the published ports stay on the
    # host's loopback.
    command:
      - --set=modbus.host=0.0.0.0
      - --set=web.host=0.0.0.0
      - --set=logging.event_log=/var/lib/thermal-gateway/events.jsonl
      - --set=web.token_file=/run/secrets/web_token
    ports:
      - "127.0.0.1:5020:5020"
      - "127.0.0.1:8080:8080"
    volumes:
      - thermal-gateway-demo-data:/var/lib/thermal-gateway
    secrets:
      - source: web_token
        target: web_token
        uid: "10001"
        mode: 0400
    # No capability and no privilege gain: the gateway needs none (ports above 1023 inside the container).
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    stop_grace_period: 5s   # SIGTERM: final STOP telegram for the shutdown grace, log flush, exit 0
volumes:
  thermal-gateway-demo-data:
secrets:
  web_token:
    file: ${THERMAL_GATEWAY_TOKEN_FILE:-./web-token}
