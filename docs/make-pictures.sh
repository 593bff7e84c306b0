#!/usr/bin/env bash
# Regenerates the pictures under docs/img/ that README.md shows, from short real runs:
# a short realtime serve of the built-in default with a report directory, a simulate, a flutter
# sweep over few speeds, and the IPC round-trip bench, each drawn by `aeroplant plot` (or the
# bench's --plot). Run from the repository root: `docs/make-pictures.sh` (builds release first).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bin aeroplant
bin="${CARGO_TARGET_DIR:-target}/release/aeroplant"
img=docs/img
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$img"

# The server: 5 s in real time (so that the tick lateness and both timer floors are measured).
"$bin" serve --mode realtime --duration-s 5 --quiet --instance pictures --report-dir "$work/report" >/dev/null
"$bin" plot report "$work/report" --out "$img/report.png"

# One plunge cycle of the stiffened HALE aircraft.
"$bin" simulate config/hale-aircraft.toml --csv "$work/plunge.csv" >/dev/null
"$bin" plot simulate "$work/plunge.csv" --out "$img/simulate.png"

# The Goland wing's flutter sweep over four speeds.
"$bin" flutter config/goland.toml --speeds 150:180:10 --json > "$work/flutter.json"
"$bin" plot flutter "$work/flutter.json" --out "$img/flutter.png"

# The IPC transports' round trips.
AEROPLANT_BENCH_ROUNDS=20000 cargo bench --bench ipc_latency -- --plot "$PWD/$img/ipc_latency.png"

# The live monitor of a running server (the built-in default with aeroplant-echo answering), read
# off a 110 x 38 terminal after 9 s. It needs tmux, and the workspace's binaries (release).
if command -v tmux >/dev/null 2>&1; then
  cargo build --release --workspace
  bindir="$(dirname "$bin")"
  "$bin" serve --duration-s 12 --quiet --instance pictures-monitor >/dev/null 2>&1 &
  server=$!
  sleep 1
  "$bindir/aeroplant-echo" --instance pictures-monitor >/dev/null 2>&1 &
  echo_pid=$!
  tmux new-session -d -s aeroplant-pictures -x 110 -y 38 "$bin monitor --instance pictures-monitor"
  sleep 9
  tmux capture-pane -p -t aeroplant-pictures | sed -e 's/[[:space:]]*$//' -e '/^$/d' > "$img/monitor.txt"
  tmux send-keys -t aeroplant-pictures q
  wait "$server" || true
  kill "$echo_pid" 2>/dev/null || true
else
  echo "tmux not found: $img/monitor.txt not regenerated" >&2
fi
