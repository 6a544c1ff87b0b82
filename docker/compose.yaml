# Production: a PureThermal2 camera on USB, Modbus TCP on port 502, CANopen on the host's can0.
#   mkdir -p docker/profiles && cp profiles/purethermal.yaml docker/profiles/site.yaml   # then edit it
#   export VIDEO_GID=$(getent group video | cut -d: -f3) PLUGDEV_GID=$(getent group plugdev | cut -d: -f3)
#   docker compose -f docker/compose.yaml up -d          (podman: see docs/deployment.md)
# Host networking: socketcan interfaces (can0) live in the host's network namespace, so the container
# shares it; Modbus port 502 and the web port are then published on the host directly. The container has
# no capability (cap_drop: ALL), so binding 502 needs the host's net.ipv4.ip_unprivileged_port_start <= 502
# (or the profile's modbus.port above 1023 and a host redirect): docs/deployment.md, "Port 502".
services:
  thermal-gateway:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: thermal-gateway:0.1.0
    restart: unless-stopped
    network_mode: host
    environment:
      THERMAL_GATEWAY_PROFILE: /etc/thermal-gateway/profile.yaml
    volumes:
      - type: bind                       # your commissioned profile; a missing file is an error, not a
        source: ./profiles/site.yaml     # directory Docker creates in its place
        target: /etc/thermal-gateway/profile.yaml
        read_only: true
        bind:
          create_host_path: false
      - thermal-gateway-data:/var/lib/thermal-gateway                  # event log
      - /dev:/dev                                                      # camera nodes, see below
    # The camera: /dev bind-mounted (so /dev/videoN and /dev/bus/usb nodes that appear after the board
    # re-enumerates, e.g. after the recovery ladder's USB reset, are visible in the container) and cgroup
    # rules that allow only video4linux (major 81) and USB devices (major 189). A `devices:` entry would
    # copy the nodes once at start and never follow a re-enumeration.
    device_cgroup_rules:
      - "c 81:* rmw"
      - "c 189:* rmw"
    # The host's numeric group IDs of the device nodes' groups (names would resolve inside the image,
    # where they may have other IDs or not exist).
    group_add:
      - "${VIDEO_GID:?set VIDEO_GID to the host's video group ID (getent group video)}"
      - "${PLUGDEV_GID:?set PLUGDEV_GID to the host's plugdev group ID (getent group plugdev)}"
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    # A page bound off loopback needs a token: put it in a file readable by uid 10001 and uncomment
    # (and add --set=web.token_file=/run/secrets/web_token, or web.token_file in the profile):
    # secrets:
    #   - web_token
    stop_grace_period: 5s   # SIGTERM: final STOP telegram for the shutdown grace, EMCY, log flush, exit 0
volumes:
  thermal-gateway-data:
# secrets:
#   web_token:
#     file: ./web-token
