#!/usr/bin/env bash
# Browser test of `ipso serve` in Debian's Chromium: start the server on a free port, start
# chromedriver, run maze.mjs (Node's fetch speaks WebDriver; no npm packages), stop both.
# Usage: crates/ipso-serve/tests/browser/run.sh [SCREENSHOT]  (default docs/figures/serve.png)
# Builds the workspace first (a no-op when built); installs chromium and chromium-driver with
# apt-get when they are missing (as root, as CI runs).
set -euo pipefail
cd "$(dirname "$0")/../../../.."
shot="${1:-docs/figures/serve.png}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/ipso/target}"

if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then
  echo "== installing chromium and chromium-driver"
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y chromium chromium-driver >/dev/null 2>&1 \
    || { apt-get update >/dev/null && apt-get install -y chromium chromium-driver >/dev/null; }
fi
command -v node >/dev/null || { echo "node (v18 or later) is needed for the browser test" >&2; exit 1; }
cargo build --release --workspace --quiet
ipso="$CARGO_TARGET_DIR/release/ipso"

work="$(mktemp -d)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  rm -rf "$work"
}
trap cleanup EXIT

"$ipso" serve --port 0 >"$work/serve.log" 2>&1 &
pids+=($!)
for _ in $(seq 300); do grep -q "open http" "$work/serve.log" && break; sleep 0.1; done
url="$(grep -o 'http://[0-9.:]*/' "$work/serve.log" | head -1 || true)"
[ -n "$url" ] || { echo "the server did not start:" >&2; cat "$work/serve.log" >&2; exit 1; }

port=$(( 20000 + RANDOM % 20000 ))
chromedriver --port="$port" >"$work/driver.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do curl -fs "http://127.0.0.1:$port/status" >/dev/null 2>&1 && break; sleep 0.1; done

mkdir -p "$(dirname "$shot")"
echo "== browser test: $url (screenshot: $shot)"
if ! node crates/ipso-serve/tests/browser/maze.mjs "$url" "http://127.0.0.1:$port" "$shot" "$work/profile"; then
  echo "-- server log:" >&2; cat "$work/serve.log" >&2
  echo "-- chromedriver log (last 20 lines):" >&2; tail -20 "$work/driver.log" >&2
  exit 1
fi
echo "== browser test passed"
