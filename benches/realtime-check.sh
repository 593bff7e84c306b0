#!/usr/bin/env bash
# The 60-second real-time check: `aeroplant serve` on its built-in default
# configuration, realtime, with `aeroplant-echo` connected, then the percentile table (step,
# lateness, the floor before serving and the floor measured during serving) and the criterion
# "server lateness within 10% of the floor at p99, no overrun caused by compute".
#
# usage: benches/realtime-check.sh [--seconds S] [--tuned] [--fifo PRIO] [--no-build]
#                                   [--config FILE] [--set KEY=VALUE]...
#   --seconds S   simulated (= wall, at real-time factor 1) seconds to serve (default 60)
#   --tuned       lock memory (server.lock_memory=true) and place the threads:
#                 server.cpu_affinity=[1,0] puts the step thread alone on CPU 0 and the helpers
#                 on CPU 1, and the echo runs on CPU 1 too (so that device interrupts routed
#                 to CPU 1, see /proc/interrupts, stay off the step thread)
#   --fifo PRIO   also ask for SCHED_FIFO at PRIO (server.realtime_priority)
#   --no-build    use the binaries in target/release as they are
#   --config FILE serve this configuration instead of the built-in default (e.g.
#                 config/hale-aircraft-free-wake.toml, the free-wake real-time case)
#   --set K=V     passed on to `aeroplant serve`
# Needs a quiet machine for figures worth quoting: the load is printed before and after.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
seconds=60
build=1
tuned=0
fifo=0
sets=()
config=()
while [[ $# -gt 0 ]]; do
    case "$1" in
        --seconds) seconds="$2"; shift 2 ;;
        --tuned) tuned=1; shift ;;
        --fifo) fifo="$2"; shift 2 ;;
        --no-build) build=0; shift ;;
        --set) sets+=(--set "$2"); shift 2 ;;
        --config) config=("$2"); shift 2 ;;
        -h|--help) sed -n '2,22p' "$0"; exit 0 ;;
        *) echo "unknown argument: $1" >&2; exit 2 ;;
    esac
done

if [[ $build == 1 ]]; then
    (cd "$root" && cargo build --release --workspace --quiet)
fi
bin="$root/target/release"
for b in aeroplant aeroplant-echo; do
    [[ -x "$bin/$b" ]] || { echo "$bin/$b missing (cargo build --release --workspace)" >&2; exit 1; }
done

echo_args=()
if [[ $tuned == 1 ]]; then
    sets+=(--set server.lock_memory=true --set 'server.cpu_affinity=[1,0]')
    echo_args+=(--cpus 1)
fi
if [[ $fifo != 0 ]]; then
    sets+=(--set "server.realtime_priority=$fifo")
fi

instance="rtcheck-$$"
out="$(mktemp -d "${TMPDIR:-/tmp}/aeroplant-rtcheck.XXXXXX")"
echo "== load before"
uptime
top -bn1 | sed -n '7,12p'

"$bin/aeroplant-echo" --instance "$instance" --seconds "$((${seconds%.*} + 120))" \
    "${echo_args[@]}" > "$out/echo.txt" 2>&1 &
echo_pid=$!
trap 'kill "$echo_pid" 2>/dev/null || true' EXIT

cmd=("$bin/aeroplant" serve "${config[@]}" --duration-s "$seconds" --instance "$instance" --quiet
     --report-dir "$out" --report-json "$out/report.json" "${sets[@]}")
echo "== ${cmd[*]}"
echo "   with: $bin/aeroplant-echo --instance $instance ${echo_args[*]}"
"${cmd[@]}" > "$out/serve.txt" 2> "$out/serve.err" || {
    echo "server failed:" >&2; cat "$out/serve.err" >&2; exit 1; }
wait "$echo_pid" 2>/dev/null || true
trap - EXIT

echo "== load after"
uptime
echo "== server"
cat "$out/serve.txt"
echo "== echo"
cat "$out/echo.txt"
echo "== criterion (p99 lateness within 10% of the floor; no compute overrun)"
python3 - "$out/report.json" <<'EOF'
import json, sys
r = json.load(open(sys.argv[1]))
h = r["histograms"]
lat = h["lateness_us"]["p99"]
comp = r["compute_overruns"]
c = r["counters"]
print(f"overruns {r['overruns']} (compute {comp}, preempted {c['preempted_overruns']} of which worker "
      f"{c['worker_preempted_overruns']}, slowed {c['slowed_overruns']}, "
      f"late start {c['late_start_overruns']})")
for key, what in [("floor_lateness_us", "floor before serving"),
                  ("floor_concurrent_lateness_us", "floor during serving")]:
    f = h[key]["p99"]
    ok = f > 0 and lat <= 1.1 * f
    ratio = lat / f if f > 0 else float("nan")
    # Three decimals: with the spin's own clock read as the tick's start both can be as small
    # as the interval between two reads of the spin.
    print(f"{what:<22} p99 {f:10.3f} us   server p99 {lat:10.3f} us   ratio {ratio:6.2f}   "
          f"{'within 10%' if ok else 'NOT within 10%'}   (server - floor {1000 * (lat - f):+.0f} ns)")
g = h["spin_gap_us"]
print(f"what made ticks late: {c['overslept_ticks']} sleeps returned after the tick; longest pause "
      f"while spinning for a tick p99 {g['p99']:.1f} us, p99.9 {g['p99_9']:.1f} us (spin_gap_us)")
e = r["environment"]
print(f"environment: policy {e['scheduling_policy']} prio {e['scheduling_priority']}, step thread "
      f"on {e['step_thread_cpu_affinity']}, helpers on {e['helper_cpu_affinity']}, mlockall "
      f"{'granted' if e['mlockall_granted'] else 'not granted/asked'}, refused {e['refused']}")
u = r["step_loop_usage"]
print(f"step loop: {u['minor_faults']} minor / {u['major_faults']} major faults, "
      f"{u['involuntary_switches']} involuntary switches")
EOF
echo "== compute overruns (overruns.csv: wall, step-thread CPU, worker CPU and stage times, us)"
awk -F, 'NR == 1 || $2 == "compute"' "$out/overruns.csv" | head -25
echo "reports in $out"
