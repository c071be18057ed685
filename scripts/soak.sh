#!/usr/bin/env bash
# Soak test of the three-process loop: a long realtime run, quiet or under
# full CPU load (stress-ng on every CPU, installed here if missing).
#
#   scripts/soak.sh quiet [SECONDS] [CONFIG]   # default 600 s, configs/paper-pd.toml
#   scripts/soak.sh load  [SECONDS] [CONFIG]
#
# Writes out/soak-<condition>/ (run.mcap, misses.json, histograms) and
# out/soak-<condition>/summary.json (npd run --json), and prints the figures
# docs/measured.md reports: steps recorded, misses and their causes, RSS
# growth, exit status.
set -euo pipefail
cd "$(dirname "$0")/.."
condition=${1:?usage: scripts/soak.sh quiet|load [SECONDS] [CONFIG]}
seconds=${2:-600}
config=${3:-configs/paper-pd.toml}
case "$condition" in quiet|load) ;; *) echo "soak.sh: condition must be quiet or load, got $condition" >&2; exit 2 ;; esac
out="out/soak-$condition"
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
./target/release/npd run "$config" --duration "$seconds" --out "$out" --json > "$out/summary.json"
status=$?
set -e
python3 - "$out/summary.json" "$status" "$condition" "$seconds" <<'PY'
import json, sys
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
PY
exit "$status"
