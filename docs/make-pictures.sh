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
