#!/usr/bin/env bash
# How often the first steps of a run miss their deadline, against the later
# steps: RUNS one-second realtime runs of each CONFIG, and for each the
# deadline misses in steps 0-9 and in steps 10 on, from DIR/plant-summary.json.
#
#   scripts/cold-start.sh [--npd BIN]... [--runs N] CONFIG...
#
# With two or more --npd binaries (say an older build and this one), the runs
# alternate between them, A B A B, so that the machine's load falls on each
# alike. Prints one line per binary and config:
#   BIN CONFIG: steps 0-9: M misses in R×10 steps (rate); steps 10+: M in S (rate); P(...)
# where P is the chance of M or more misses in steps 0-9 if they missed at the
# later steps' rate (small: the first steps are worse), and, per run, which of
# steps 0-9 missed. Needs python3 (for the JSON).
set -euo pipefail
cd "$(dirname "$0")/.."

bins=()
runs=20
configs=()
while [ $# -gt 0 ]; do
  case "$1" in
    --npd) bins+=("$2"); shift 2 ;;
    --runs) runs="$2"; shift 2 ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    -*) echo "cold-start.sh: unknown option $1" >&2; exit 2 ;;
    *) configs+=("$1"); shift ;;
  esac
done
[ ${#configs[@]} -gt 0 ] || { echo "cold-start.sh: give at least one CONFIG" >&2; exit 2; }
if [ ${#bins[@]} -eq 0 ]; then
  cargo build --release --quiet
  bins=(target/release/npd)
fi
for b in "${bins[@]}"; do
  [ -x "$b" ] || { echo "cold-start.sh: $b is not an executable" >&2; exit 2; }
done

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
for cfg in "${configs[@]}"; do
  for ((r = 0; r < runs; r++)); do
    for i in "${!bins[@]}"; do
      out="$work/$i/$(basename "$cfg")/$r"
      mkdir -p "$out"
      # A run's exit status (a machine-made watchdog trip, say) is data here.
      "${bins[$i]}" run "$cfg" --duration 1 --out "$out" --json >"$out/summary.json" 2>"$out/stderr" || true
    done
  done
done

python3 - "$work" "$runs" "${bins[@]}" -- "${configs[@]}" <<'EOF'
import json, math, os, sys
work, runs = sys.argv[1], int(sys.argv[2])
rest = sys.argv[3:]
sep = rest.index("--")
bins, configs = rest[:sep], rest[sep + 1:]
for i, b in enumerate(bins):
    for cfg in configs:
        early = late = early_steps = late_steps = 0
        which = []
        for r in range(runs):
            d = os.path.join(work, str(i), os.path.basename(cfg), str(r))
            try:
                p = json.load(open(os.path.join(d, "plant-summary.json")))
            except (OSError, ValueError):
                which.append("no summary")
                continue
            steps = [m["step"] for m in p["misses"]]
            first = sorted(s for s in steps if s < 10)
            early += len(first)
            late += len(steps) - len(first)
            early_steps += min(10, p["steps_run"])
            late_steps += max(0, p["steps_run"] - 10)
            which.append(",".join(map(str, first)) or "-")
        rate = lambda m, n: f"{m / n:.4f}" if n else "n/a"
        # One-sided: how likely this many misses or more in steps 0-9 would
        # be if they missed at the later steps' rate (binomial tail).
        p_late = late / late_steps if late_steps else 0.0
        tail = sum(math.comb(early_steps, j) * p_late**j * (1 - p_late) ** (early_steps - j)
                   for j in range(early, early_steps + 1)) if early else 1.0
        print(f"{b} {cfg}: steps 0-9: {early} misses in {early_steps} steps ({rate(early, early_steps)}); "
              f"steps 10+: {late} in {late_steps} ({rate(late, late_steps)}); "
              f"P(>= {early} in steps 0-9 at the later rate) = {tail:.2g}")
        print(f"  steps 0-9 that missed, per run: {' '.join(which)}")
EOF
