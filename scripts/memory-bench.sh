#!/usr/bin/env bash
# Memory against run length: peak RSS of `npd run`'s own process (its
# VmHWM, followed by scripts/rss_watch.py up to its exit) and of `npd info`
# and `npd report` on the log (wait4, /usr/bin/time), for realtime runs of
# each duration given.
#
#   scripts/memory-bench.sh [SECONDS...]       # default: 20 120 600
#   NPD=path/to/npd MEM_OUT=DIR MODE=lockstep scripts/memory-bench.sh 20 200
#
# Prints one table row per duration (and writes DIR/<seconds>/: the run's
# output, rss.jsonl, readers.txt). docs/measured.md holds the figures.
set -euo pipefail
cd "$(dirname "$0")/.."
npd=${NPD:-./target/release/npd}
out=${MEM_OUT:-out/memory-bench}
mode=${MODE:-realtime}
config=${CONFIG:-configs/paper-pd.toml}
[ $# -gt 0 ] || set -- 20 120 600
printf '%8s %10s %10s %14s %12s %12s %10s %10s\n' "run [s]" steps "log [MB]" "npd run [MB]" "info [MB]" "report [MB]" "info [s]" "report [s]"
for seconds in "$@"; do
    dir="$out/$seconds"
    rm -rf "$dir"
    mkdir -p "$dir"
    set +e
    "$npd" run "$config" --mode "$mode" --duration "$seconds" --out "$dir" --json > "$dir/summary.json" &
    pid=$!
    python3 scripts/rss_watch.py "$pid" "$dir/rss.jsonl" 10 &
    watch=$!
    wait "$pid"
    status=$?
    wait "$watch"
    set -e
    /usr/bin/time -f "%M %e" -o "$dir/info.time" "$npd" info "$dir/run.mcap" --json > "$dir/info.json"
    /usr/bin/time -f "%M %e" -o "$dir/report.time" "$npd" report "$dir/run.mcap" --out "$dir/report" --json > "$dir/report.json"
    python3 - "$dir" "$seconds" "$status" <<'PY'
import json, os, sys
d, seconds, status = sys.argv[1], sys.argv[2], sys.argv[3]
run = [json.loads(l) for l in open(os.path.join(d, "rss.jsonl"))]
hwm = max(r["hwm_kb"] for r in run if r["role"] == "npd run")
steps = json.load(open(os.path.join(d, "info.json")))["steps_recorded"]
info = open(os.path.join(d, "info.time")).read().split()
report = open(os.path.join(d, "report.time")).read().split()
size = os.path.getsize(os.path.join(d, "run.mcap")) / 1e6
print(f"{seconds:>8} {steps:>10} {size:>10.1f} {hwm / 1e3:>14.1f} {int(info[0]) / 1e3:>12.1f} "
      f"{int(report[0]) / 1e3:>12.1f} {float(info[1]):>10.2f} {float(report[1]):>10.2f}"
      + ("" if status == "0" else f"   (npd run exit status {status})"))
PY
done
