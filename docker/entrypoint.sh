#!/bin/sh
# Container entry point (the test suite runs it from a venv too): the gateway with the profile named by
# $THERMAL_GATEWAY_PROFILE (the same variable `thermal-gateway health` reads); extra arguments go to `run`.
# The arguments are recorded (NUL-separated) in $THERMAL_GATEWAY_RUN_ARGS when it is set, so that the
# HEALTHCHECK's `thermal-gateway health` probes the ports and the profile the gateway was started with.
set -eu
: "${THERMAL_GATEWAY_PROFILE:=/etc/thermal-gateway/profile.yaml}"
export THERMAL_GATEWAY_PROFILE
if [ -n "${THERMAL_GATEWAY_RUN_ARGS:-}" ]; then
  # Not fatal: without the record, health falls back to the profile alone.
  (umask 077 && : > "$THERMAL_GATEWAY_RUN_ARGS" && { [ $# -eq 0 ] || printf '%s\0' "$@" > "$THERMAL_GATEWAY_RUN_ARGS"; }) \
    || echo "entrypoint: cannot record the run arguments in $THERMAL_GATEWAY_RUN_ARGS" >&2
fi
exec thermal-gateway run "$@"
