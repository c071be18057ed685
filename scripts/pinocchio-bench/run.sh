#!/usr/bin/env bash
# Times Pinocchio's C++ crba, computeGeneralizedGravity, nonLinearEffects,
# aba and rnea on the robots of configs/robots/ (default: ur5 and panda, the
# latter with its finger joints locked at 0), in three builds of bench.cpp,
# prints a table of ns per call and writes the figures as JSON to OUT.json.
#
#   scripts/pinocchio-bench/run.sh OUT.json [ROBOT ...]     (ur5 panda kinova)
#
# Env: BENCH_STATES (1000), BENCH_REPS (201), BENCH_ROUNDS (3: every
# bench run is done that many times, round-robin, the table giving the
# lowest min and the median of the medians). Not part of the project's
# build or CI: the binaries go to target/pinocchio-bench/. See README.md.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
[ $# -ge 1 ] || { echo "usage: $0 OUT.json [ROBOT ...]" >&2; exit 2; }
out="$1"; shift
robots=("$@")
[ ${#robots[@]} -gt 0 ] || robots=(ur5 panda)
states="${BENCH_STATES:-1000}"
reps="${BENCH_REPS:-201}"
rounds="${BENCH_ROUNDS:-3}"

py="$(bash "$root/python/setup-venv.sh")"
prefix="$("$py" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/cmeel.prefix"
[ -d "$prefix/include/pinocchio" ] || { echo "run.sh: no Pinocchio headers under $prefix" >&2; exit 1; }

# Eigen's headers are not in the wheels: Debian's libeigen3-dev.
if [ ! -f /usr/include/eigen3/Eigen/Core ]; then
    if [ "$(id -u)" = 0 ]; then
        echo "run.sh: installing libeigen3-dev" >&2
        apt-get update -qq >&2 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libeigen3-dev >&2
    else
        echo "run.sh: needs Eigen's headers: apt-get install libeigen3-dev" >&2; exit 1
    fi
fi

# The compile definitions of the installed CMake targets (what
# target_link_libraries(... pinocchio::pinocchio) would give): the
# header-only builds take pinocchio_headers', the build linked to the
# wheel's libpinocchio_default.so also pinocchio_default's (with coal's,
# which it names by generator expression).
defs() {
    "$py" - "$prefix/lib/cmake" "$@" <<'EOF'
import re, sys, glob
files = glob.glob(sys.argv[1] + "/*/*Targets.cmake")
text = "".join(open(f).read() for f in files)
def props(target):
    m = re.search(r"set_target_properties\(" + re.escape(target)
                  + r" PROPERTIES(.*?)\n\)", text, re.S)
    if not m:
        sys.exit(f"run.sh: no CMake target {target}")
    d = re.search(r'INTERFACE_COMPILE_DEFINITIONS "([^"]*)"', m.group(1))
    out = []
    for item in (d.group(1).split(";") if d else []):
        g = re.fullmatch(r"\\?\$<TARGET_PROPERTY:([^,]+),"
                         r"INTERFACE_COMPILE_DEFINITIONS>", item)
        out += props(g.group(1)) if g else [item]
    return out
seen = []
for t in sys.argv[2:]:
    seen += [d for d in props(t) if d not in seen]
print(" ".join("-D" + d for d in seen))
EOF
}
hdr_defs="$(defs pinocchio::pinocchio_headers)"
lib_defs="$(defs pinocchio::pinocchio_headers pinocchio::pinocchio_default)"

build="$root/target/pinocchio-bench"
mkdir -p "$build"
common="-std=c++17 -O3 -DNDEBUG -I$prefix/include -I/usr/include/eigen3"
declare -A flags=(
    [lib]="$common $lib_defs"
    [header]="$common $hdr_defs"
    [native]="$common $hdr_defs -march=native"
)
# No -march=native for the build linked to the library: Eigen's alignment
# (EIGEN_MAX_ALIGN_BYTES) would differ from the library's, an ABI break.
declare -A libs=([lib]="-L$prefix/lib -Wl,-rpath,$prefix/lib -lpinocchio_default" [header]="" [native]="")
variants=(lib header native)

# Each build takes about 2 minutes (Pinocchio's headers): rebuilt only when
# bench.cpp or the flags change, the three at once.
pids=()
for v in "${variants[@]}"; do
    cmd="g++ ${flags[$v]} -DBENCH_VARIANT=$v $here/bench.cpp -o $build/bench-$v ${libs[$v]}"
    if [ -x "$build/bench-$v" ] && [ "$build/bench-$v" -nt "$here/bench.cpp" ] \
        && [ "$(cat "$build/bench-$v.cmd" 2>/dev/null)" = "$cmd" ]; then
        continue
    fi
    echo "run.sh: building bench-$v (log: $build/bench-$v.log)" >&2
    # The -march=native build warns (-Wstringop-overread, inside Eigen's
    # AVX-512 stores in Pinocchio's composite joint): kept in the log.
    ( if eval "$cmd" > "$build/bench-$v.log" 2>&1; then echo "$cmd" > "$build/bench-$v.cmd"
      else tail -n 30 "$build/bench-$v.log" >&2; exit 1; fi ) &
    pids+=($!)
done
failed=0
for p in "${pids[@]}"; do wait "$p" || failed=1; done
[ $failed = 0 ] || { echo "run.sh: a build failed" >&2; exit 1; }

pin_cpu=()
if command -v taskset >/dev/null && [ "$(nproc)" -gt 1 ]; then pin_cpu=(taskset -c 1); fi

results=()
for r in "${robots[@]}"; do
    urdf="$root/configs/robots/$r.urdf"
    [ -f "$urdf" ] || { echo "run.sh: no $urdf" >&2; exit 2; }
done
lock_args() {
    [ "$1" = panda ] && echo "--lock panda_finger_joint1=0 --lock panda_finger_joint2=0"
    return 0
}
for r in "${robots[@]}"; do
    # shellcheck disable=SC2046
    "$py" "$here/export_model.py" --urdf "$root/configs/robots/$r.urdf" $(lock_args "$r") \
        --out "$build/$r.model.txt"
done
for ((k = 1; k <= rounds; k++)); do
    for r in "${robots[@]}"; do
        for v in "${variants[@]}"; do
            res="$build/$r.$v.$k.json"
            "${pin_cpu[@]}" "$build/bench-$v" "$build/$r.model.txt" --states "$states" --reps "$reps" > "$res"
            if [ "$k" = 1 ]; then
                # The C++ model must be Python's: M, g, c, aba, rnea at one state.
                # shellcheck disable=SC2046
                "$py" "$here/export_model.py" --urdf "$root/configs/robots/$r.urdf" $(lock_args "$r") \
                    --check "$res"
            fi
            results+=("$res")
        done
    done
done

"$py" - "$out" "${results[@]}" <<EOF
import json, subprocess, sys, platform, os
import pinocchio
out, files = sys.argv[1], sys.argv[2:]
runs = [json.load(open(f)) for f in files]
for r in runs:
    r.pop("check"); r.pop("sink")
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo")
            if l.startswith("model name")), platform.processor())
gxx = subprocess.run(["g++", "--version"], capture_output=True,
                     text=True).stdout.splitlines()[0]
doc = {"pinocchio_version": pinocchio.__version__, "cpu": cpu,
       "nproc": os.cpu_count(), "compiler": gxx,
       "flags": {"lib": """${flags[lib]} ${libs[lib]}""",
                 "header": """${flags[header]}""",
                 "native": """${flags[native]}"""},
       "states": $states, "reps": $reps, "rounds": $rounds, "runs": runs}
with open(out, "w") as f:
    json.dump(doc, f, indent=1)
    f.write("\n")
algos = list(runs[0]["ns_per_call"])
variants = list(dict.fromkeys(r["variant"] for r in runs))
import statistics
print(f"Pinocchio {pinocchio.__version__} C++, ns/call: lowest min / median "
      f"of the medians, over {doc['rounds']} runs of {doc['reps']} passes "
      f"of {doc['states']} states; {cpu}, {doc['nproc']} cores; {gxx}")
print(f"{'robot':8} {'algorithm':11}" + "".join(f"{v:>18}" for v in variants))
for name in dict.fromkeys(r["name"] for r in runs):
    for a in algos:
        cells = []
        for v in variants:
            ts = [x["ns_per_call"][a] for x in runs
                  if x["name"] == name and x["variant"] == v]
            lo = min(t["min"] for t in ts)
            med = statistics.median(t["median"] for t in ts)
            cells.append(f"{lo:8.0f} / {med:6.0f}")
        print(f"{name:8} {a:11}" + "".join(f"{c:>18}" for c in cells))
print(f"(written to {out})")
EOF
