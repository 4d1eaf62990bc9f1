#!/usr/bin/env bash
# `make demo`: the robot node on the ORCA course running its autonomous mission, and the operator
# console on http://127.0.0.1:$PORT. Watch it; take the lease to drive it in any mode; release the
# lease to hand it back (the mission resumes). Ctrl-C stops both.
set -euo pipefail
VENV=${VENV:-.venv}
PORT=${PORT:-8080}
TOKEN=${TOKEN:-$(head -c 8 /dev/urandom | od -An -tx1 | tr -d ' \n')}
OUT=${OUT:-out}
ENDPOINT=${ENDPOINT:-tcp/127.0.0.1:7447}  # where the robot listens and the console connects
mkdir -p "$OUT"
"$VENV/bin/pronghorn" robot --world orca --mode autonomous --mission orca --token "$TOKEN" --listen "$ENDPOINT" \
  --record "$OUT/orca_demo.mcap" --duration "${DURATION:-900}" &
ROBOT=$!
trap 'kill $ROBOT 2>/dev/null || true; wait $ROBOT 2>/dev/null || true' EXIT INT TERM
sleep 3
echo "pronghorn demo: open http://127.0.0.1:$PORT/?token=$TOKEN  (the console's own line below has the same URL)"
"$VENV/bin/pronghorn" console --token "$TOKEN" --port "$PORT" --connect "$ENDPOINT"
