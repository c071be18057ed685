#!/usr/bin/env bash
# Soak test of the three-process loop: a long realtime run, quiet or under
# full CPU load (stress-ng on every CPU, installed here if missing).
#
#   scripts/soak.sh quiet [SECONDS] [CONFIG]   # default 600 s, configs/paper-pd.toml
#   scripts/soak.sh load  [SECONDS] [CONFIG]
#   SOAK_OUT=DIR scripts/soak.sh quiet 3600    # output elsewhere (default out/soak-<condition>)
#
# Writes DIR (run.mcap, misses.json, histograms), DIR/summary.json (npd run
# --json), DIR/rss.jsonl (every process's RSS every 10 s and at its end,
# scripts/rss_watch.py), and DIR/info.json and DIR/report/ with how long
# `npd info` and `npd report` took on the log (DIR/readers.txt), and prints
# the figures docs/measured.md reports: steps recorded of planned, misses and
# their causes, RSS at the start and the end of each process, the log's
# size, the readers' time and peak RSS, exit status.
set -euo pipefail
cd "$(dirname "$0")/.."
condition=${1:?usage: scripts/soak.sh quiet|load [SECONDS] [CONFIG]}
seconds=${2:-600}
config=${3:-configs/paper-pd.toml}
case "$condition" in quiet|load) ;; *) echo "soak.sh: condition must be quiet or load, got $condition" >&2; exit 2 ;; esac
out="${SOAK_OUT:-out/soak-$condition}"
mkdir -p "$out"
cargo build --release --quiet
load_pid=
if [ "$condition" = load ]; then
    if ! command -v stress-ng >/dev/null; then
        echo "soak.sh: installing stress-ng" >&2
        (apt-get update -qq && apt-get install -y -qq stress-ng) >/dev/null \
            || { echo "soak.sh: could not install stress-ng" >&2; exit 1; }
    fi
    # STRESS_NICE=19 gives the load to idle time only (other work on the
    # machine goes first); the loop runs SCHED_FIFO above both.
    nice -n "${STRESS_NICE:-0}" stress-ng --cpu "$(nproc)" --timeout "$((seconds + 30))s" --quiet &
    load_pid=$!
    trap 'kill "$load_pid" 2>/dev/null || true' EXIT
fi
set +e
./target/release/npd run "$config" --duration "$seconds" --out "$out" --json > "$out/summary.json" &
npd_pid=$!
python3 scripts/rss_watch.py "$npd_pid" "$out/rss.jsonl" 10 &
watch_pid=$!
wait "$npd_pid"
status=$?
wait "$watch_pid"
# The readers of the log, timed: wall time [s] and peak RSS [kB].
/usr/bin/time -f "npd info: %e s, peak RSS %M kB" -a -o "$out/readers.txt" \
    ./target/release/npd info "$out/run.mcap" --json > "$out/info.json"
/usr/bin/time -f "npd report: %e s, peak RSS %M kB" -a -o "$out/readers.txt" \
    ./target/release/npd report "$out/run.mcap" --out "$out/report" --json > "$out/report.json"
set -e
python3 - "$out/summary.json" "$status" "$condition" "$seconds" "$out" <<'PY'
import json, os, sys
v = json.load(open(sys.argv[1]))
causes = {k: n for k, n in v["miss_causes"].items() if n}
print(f"soak {sys.argv[3]} {sys.argv[4]} s: {v['recorded_steps']} of {v['steps_run']} steps recorded, "
      f"{v['deadline_misses']} deadline misses {causes}, watchdog trips {len(v['controller_lost_at'])} "
      f"(not the controller's: {v['watchdog_trips_not_controllers']}), "
      f"RSS growth {{{', '.join(f'{k} {b / 1e6:.2f} MB' for k, b in v['rss_growth_bytes'].items())}}}, "
      f"exit status {sys.argv[2]}")
for l in v["latency"]:
    if l["name"] in ("plant_wake_late", "plant_round_trip"):
        print(f"  {l['name']}: p50 {l['p50'] / 1e3:.1f} us, p99 {l['p99'] / 1e3:.1f} us, max {l['max'] / 1e3:.1f} us")
out = sys.argv[5]
print(f"  steps recorded {v['recorded_steps']} of {v['steps_planned']} planned")
# "At the start": the first sample 10 s in (the loop running), else the first.
first, last = {}, {}
for line in open(os.path.join(out, "rss.jsonl")):
    r = json.loads(line)
    if r.get("last"):
        last[r["role"]] = r
    elif r["role"] not in first or (first[r["role"]]["t"] < 10 <= r["t"]):
        first[r["role"]] = r
for role, r in first.items():
    e = last.get(role, r)
    print(f"  RSS {role}: {r['rss_kb'] / 1e3:.1f} MB at {r['t']:.0f} s, {e['rss_kb'] / 1e3:.1f} MB at its end ({e['t']:.0f} s), peak {e['hwm_kb'] / 1e3:.1f} MB")
print(f"  log {os.path.getsize(os.path.join(out, 'run.mcap')) / 1e6:.1f} MB")
for line in open(os.path.join(out, "readers.txt")):
    print("  " + line.strip())
PY
exit "$status"
