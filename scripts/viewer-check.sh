#!/usr/bin/env bash
# Opens npd-rt logs in a real viewer and checks what it shows.
#
# The viewer is Foxglove Studio 1.48, the app bundle of the npm package
# @foxglove/studio-base (the open-source Studio that Lichtblick forked), run
# in headless Chromium with the layout each run writes (docs/foxglove-layout.json
# for the paper's arm). Four logs are made: a realtime NPD run, a lockstep PD
# run, a PD run whose recorder is killed (npd run rebuilds its log), and a
# lockstep run of the Panda (a URDF arm, seven joints plotted). Each is opened from a local HTTP server,
# the way Studio opens a remote file, and checked against `npd info --json`
# and the log's own messages (scripts/viewer-check/check.mjs says how). The
# check is first run on broken copies of a log, each of which it must fail.
#
# With --lichtblick APP, the same logs and the same self-test are opened in
# a Lichtblick web build APP (scripts/viewer-check/build-lichtblick.sh makes
# one from a Lichtblick checkout), and a live run is watched in it:
# `npd run --live` of swing-pd.toml, Open connection (Foxglove WebSocket).
#
# Usage: scripts/viewer-check.sh [--lichtblick APP] [OUT]   (default out/viewer-check)
# Installs what it needs: Debian's chromium (apt, as root or with sudo) and
# the npm packages of scripts/viewer-check/package-lock.json.
# Exit status: 0 every check passed; 1 a check failed; 2 a tool is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
app=""
if [ "${1:-}" = "--lichtblick" ]; then
  [ -n "${2:-}" ] && [ -f "$2/index.html" ] ||
    { echo "viewer check: --lichtblick needs a Lichtblick web build (a directory with index.html)" >&2; exit 2; }
  app=$(realpath "$2")
  shift 2
fi
out=$(realpath -m "${1:-out/viewer-check}")

if ! command -v chromium >/dev/null; then
  echo "viewer check: installing Debian's chromium" >&2
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo=sudo
  $sudo apt-get install -y -qq chromium >/dev/null ||
    { $sudo apt-get update -qq && $sudo apt-get install -y -qq chromium >/dev/null; }
fi
for tool in chromium node npm cargo; do
  command -v "$tool" >/dev/null || { echo "viewer check: $tool is not installed" >&2; exit 2; }
done
(cd scripts/viewer-check && npm ci --no-audit --no-fund --loglevel=error >/dev/null)

cargo build --quiet --bin npd
npd=$root/target/debug/npd
rm -rf "$out"
mkdir -p "$out"
id=viewercheck$$

# A realtime run on a shared machine may miss deadlines, and a miss the
# evidence lays on the controller makes `npd run` exit 3 (docs/faults.md);
# its log is whole all the same, and the log is what this script checks.
# Any other status (a bad config, a recording that is not complete) fails.
status=0
"$npd" run configs/paper-npd.toml --run-id "${id}a" --out "$out/npd-realtime" >/dev/null || status=$?
case $status in
  0) ;;
  3) echo "viewer check: the realtime run exited 3 (misses laid on the controller); its log is checked" >&2 ;;
  *) echo "viewer check: npd run (realtime) exited $status" >&2; exit 1 ;;
esac
"$npd" run configs/paper-pd.toml --mode lockstep --run-id "${id}b" --out "$out/pd-lockstep" >/dev/null
# A URDF arm: the Panda, drawn from primitives and moved by /tf.
"$npd" run configs/panda-npd.toml --mode lockstep --duration 1 --run-id "${id}d" --out "$out/panda-lockstep" >/dev/null

# A recorder killed 1.3 s into the run: npd run keeps the torn file as
# run.unfinished.mcap and rebuilds run.mcap from its complete chunks (exit 4).
"$npd" run configs/paper-pd.toml --run-id "${id}c" --out "$out/pd-recorder-killed" >/dev/null 2>&1 &
run=$!
recorder=""
for _ in $(seq 200); do
  recorder=$(pgrep -f "npd recorder .*--run-id ${id}c( |$)" || true)
  [ -n "$recorder" ] && [ -e "$out/pd-recorder-killed/run.mcap" ] && break
  sleep 0.05
done
[ -n "$recorder" ] || { echo "viewer check: the recorder of the third run did not start" >&2; exit 1; }
sleep 1.3
kill -KILL "$recorder"
status=0
wait "$run" || status=$?
[ "$status" -eq 4 ] || { echo "viewer check: the run with a killed recorder ended $status, not 4" >&2; exit 1; }

cd scripts/viewer-check
check=(node check.mjs --npd "$npd" --layout "$root/docs/foxglove-layout.json")
if [ -n "$app" ]; then
  check+=(--app "$app")
  echo "== live: npd run --live watched in Lichtblick"
  "${check[@]}" --shots "$out/live" --live "$root/scripts/viewer-check/swing-pd.toml" "$out/live-run"
fi
# The paper arm's logs with docs/foxglove-layout.json (each of their runs writes
# its twin; a test keeps them equal), the check itself first run on broken
# copies of the lockstep log (each must fail), and the Panda with the layout
# its run wrote: every one of its seven joints plotted. Three at a time.
echo "== npd-rt's logs, and the check on broken copies of the lockstep log (each must fail)"
"${check[@]}" --shots "$out/shots" --self-test "$out/pd-lockstep/run.mcap" \
  "$out/npd-realtime/run.mcap" "$out/pd-recorder-killed/run.mcap" \
  --layout "$out/panda-lockstep/layout.json" "$out/panda-lockstep/run.mcap"
echo "screenshots and report.json: $out/shots"
