#!/usr/bin/env bash
# Set up, then the main job on the simulated default: start the daemon (aicd run) on the
# simulated ECP 220 in real time, move it with aicctl at tolerance 0 from a cold start
# (the daemon trains the AIC map first), run a short trajectory from stdin, show the
# learned map and the status, then stop the daemon (SIGTERM: output zeroed, map saved).
# The state directory persists in out/demo-state: run it twice and the second run loads
# the map instead of training.
# --web: afterwards keep the daemon running, start the web view (aicd web, with control:
# a fresh token in out/demo-web.token) on 127.0.0.1:${AICD_WEB_PORT:-8080}, print its URL
# (and open it where a desktop browser is at hand) until Ctrl-C.
set -euo pipefail
cd "$(dirname "$0")/.."
web=0
case "${1:-}" in
  --web) web=1 ;;
  "") ;;
  *) echo "usage: $0 [--web]" >&2; exit 2 ;;
esac
./scripts/setup.sh
mkdir -p out/demo-state
sock=out/demo.sock
log=out/demo-daemon.log
export AICD_SOCKET="$sock"
.venv/bin/aicd run --config config/sim.yaml --socket "$sock" --state-dir out/demo-state >"$log" 2>&1 &
daemon=$!
cleanup() { kill -TERM "$daemon" 2>/dev/null || true; wait "$daemon" 2>/dev/null || true; }
trap cleanup EXIT
trap 'echo "a step failed; the end of the daemon log ($log):" >&2; tail -20 "$log" >&2' ERR
# no polling: aicctl waits for the daemon to come up (--wait-daemon, 60 s by default for a
# motion), and the first move waits in the motion queue behind the cold-start training
set -x
.venv/bin/aicctl move 2000 --tol 0
.venv/bin/aicctl status
.venv/bin/aicctl move -1234 --tol 0
printf '%s\n' '# a short trajectory, one reference per line' 500 -500 3000 0 \
  | .venv/bin/aicctl run --tol 1 -
.venv/bin/aicctl map show
.venv/bin/aicctl status
set +x
if [ "$web" = 1 ]; then
  port=${AICD_WEB_PORT:-8080}
  token_file=out/demo-web.token
  (umask 077 && .venv/bin/python -c 'import secrets; print(secrets.token_urlsafe(24))' >"$token_file")
  .venv/bin/aicd web --socket "$sock" --listen "127.0.0.1:$port" --token-file "$token_file" \
    >out/demo-web.log 2>&1 &
  webpid=$!
  cleanup() {
    kill -TERM "$webpid" 2>/dev/null || true; wait "$webpid" 2>/dev/null || true
    kill -TERM "$daemon" 2>/dev/null || true; wait "$daemon" 2>/dev/null || true
  }
  for _ in $(seq 1 100); do
    if grep -q "aicd web: http" out/demo-web.log 2>/dev/null; then break; fi
    if ! kill -0 "$webpid" 2>/dev/null; then echo "aicd web exited; its log:" >&2; cat out/demo-web.log >&2; exit 1; fi
    sleep 0.1
  done
  url="http://127.0.0.1:$port/#token=$(cat "$token_file")"
  echo "web view: $url"
  echo "(read-only without the #token part; Ctrl-C stops the view and the daemon)"
  trap 'cleanup; exit 130' INT TERM
  if { [ -n "${DISPLAY:-}" ] || [ -n "${WAYLAND_DISPLAY:-}" ]; } && command -v xdg-open >/dev/null; then
    xdg-open "$url" >/dev/null 2>&1 || true
  fi
  wait "$webpid" || true
fi
cleanup
trap - EXIT
echo "daemon stopped; its log is in $log, its map in out/demo-state"
