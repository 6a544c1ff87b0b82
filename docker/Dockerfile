# Thermal safety gateway: supplementary, non-certified human-presence sensor for cobot cells.
# Build from the repository root:  docker build -f docker/Dockerfile -t thermal-gateway .
# BASE_IMAGE: a Debian bookworm image whose `python3` is Python 3.11 with its venv module. For production,
# pin it by digest (python:3.11-slim-bookworm@sha256:..., see docs/deployment.md): the packages below then
# come from that release with its security updates, and are not pinned to a revision that the mirror drops
# with the next update. scripts/image-test builds it on a locally bootstrapped Debian base.
ARG BASE_IMAGE=python:3.11-slim-bookworm
# EXTRAS=plant adds the OPC UA server and MQTT reporting (docs/plant.md; about 50 MB more); the default
# image carries what a cell needs: Modbus TCP, CANopen, the web page.
ARG EXTRAS=

# --- builder: wheels of the project and of its pinned dependencies, installed into a venv without pip ---
FROM ${BASE_IMAGE} AS builder
ARG EXTRAS
WORKDIR /src
COPY docker/requirements.txt docker/requirements-plant.txt docker/prune-venv.py docker/
COPY pyproject.toml README.md ./
COPY gateway gateway
COPY profiles profiles
# pip uses the build host's own configuration and CA bundle when they are given as build secrets
# (`--secret id=pip.conf,src=...`, `--secret id=ca.crt,src=...`: plants that intercept TLS); secrets are
# mounted for this step only and are in no layer.
RUN --mount=type=secret,id=pip.conf --mount=type=secret,id=ca.crt \
    if [ -s /run/secrets/pip.conf ]; then export PIP_CONFIG_FILE=/run/secrets/pip.conf; fi \
    && if [ -s /run/secrets/ca.crt ]; then export PIP_CERT=/run/secrets/ca.crt; fi \
    && set -- -r docker/requirements.txt && project="thermal-gateway" \
    && if [ "${EXTRAS}" = plant ]; then set -- "$@" -r docker/requirements-plant.txt; \
         project="thermal-gateway[plant]"; \
       elif [ -n "${EXTRAS}" ]; then echo "EXTRAS: '${EXTRAS}' is not one of: (empty), plant" >&2; exit 2; fi \
    && python3 -m venv /opt/build \
    && /opt/build/bin/pip wheel --no-cache-dir --disable-pip-version-check --wheel-dir /wheels "$@" . \
    && python3 -m venv --without-pip /opt/thermal-gateway \
    && /opt/build/bin/pip --python /opt/thermal-gateway/bin/python install --no-cache-dir \
       --disable-pip-version-check --no-index --find-links /wheels "$@" "$project" \
    && find /opt/thermal-gateway/lib -depth -type d -path "*/site-packages/*" -name tests -exec rm -rf {} +
# (the dependencies' own test suites, about 50 MB, are of no use in the image). SciPy's subpackages the
# gateway never imports (about 65 MB) go too; the script then runs the detectors, a teach-in and the profile
# check in the pruned venv, so the build fails here if the code starts to need one of them.
# hadolint ignore=DL3059
RUN /opt/thermal-gateway/bin/python docker/prune-venv.py profiles

# --- runtime: the base, libusb, the venv (no source tree, no build files, no pip or setuptools) ---
FROM ${BASE_IMAGE}
ARG APP_UID=10001

# libusb for pyusb (camera discovery and control); no compilers in the image. Not pinned to a Debian
# revision on purpose (see BASE_IMAGE above).
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libusb-1.0-0 \
    && rm -rf /var/lib/apt/lists/* \
    && if python3 -m pip --version >/dev/null 2>&1; then \
         python3 -m pip uninstall -y -q pip setuptools wheel; fi \
    && useradd --system --uid "${APP_UID}" --home-dir /var/lib/thermal-gateway --create-home gateway

COPY --from=builder /opt/thermal-gateway /opt/thermal-gateway
COPY profiles /etc/thermal-gateway/profiles
COPY profiles/demo.yaml /etc/thermal-gateway/profile.yaml
COPY docker/entrypoint.sh /usr/local/bin/thermal-gateway-entrypoint

# Event log and state live in a volume; the profile is mounted at /etc/thermal-gateway/profile.yaml.
# Port 502 (Modbus TCP) is privileged and the image carries no capability (it runs with --cap-drop ALL):
# publish it with a port mapping (502:5020) or lower net.ipv4.ip_unprivileged_port_start (docs/deployment.md).
WORKDIR /var/lib/thermal-gateway
VOLUME ["/var/lib/thermal-gateway"]
USER ${APP_UID}
# THERMAL_GATEWAY_RUN_ARGS: where the entry point records the arguments of `run`, so that the
# HEALTHCHECK's `thermal-gateway health` probes what the gateway was started with (--set overrides).
ENV PATH=/opt/thermal-gateway/bin:$PATH \
    THERMAL_GATEWAY_PROFILE=/etc/thermal-gateway/profile.yaml \
    THERMAL_GATEWAY_RUN_ARGS=/tmp/thermal-gateway-run.args \
    PYTHONUNBUFFERED=1

EXPOSE 502 5020 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=20s --retries=3 \
    CMD ["thermal-gateway", "health"]
ENTRYPOINT ["thermal-gateway-entrypoint"]
