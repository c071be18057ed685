#!/usr/bin/env bash
# Builds Lichtblick's web app from a checkout, for scripts/viewer-check.sh
# --lichtblick. Lichtblick is not published as an app on npm; get its source
# (github.com/lichtblick-suite/lichtblick, e.g. tag v1.28.1) another way.
#
# Usage: scripts/viewer-check/build-lichtblick.sh SRC
# Prints the web build's directory (SRC/web/.webpack). Needs node >= 20 and
# corepack (yarn 4 from the npm registry); about 2 GB of node_modules and
# 2 minutes of webpack on 2 cores.
#
# With --substitute, versions that this machine's npm registry does not have
# are replaced by ones it has (only packages off the MCAP/JSON path: the
# ROS 2 bag readers, flatbuffers reflection, the shared tsconfig and an ESLint
# plugin); the closing note of issue 12 and docs/foxglove.md say which.
# Exit status: 0 built; 1 the install or build failed; 2 bad usage.
set -euo pipefail
substitute=0
[ "${1:-}" = "--substitute" ] && { substitute=1; shift; }
src=${1:?usage: build-lichtblick.sh [--substitute] SRC}
[ -f "$src/package.json" ] && grep -q '"name": "lichtblick"' "$src/package.json" ||
  { echo "build-lichtblick: $src is not a Lichtblick checkout" >&2; exit 2; }
cd "$src"
bin=$(mktemp -d)
trap 'rm -rf "$bin"' EXIT
export COREPACK_NPM_REGISTRY=https://registry.npmjs.org COREPACK_ENABLE_DOWNLOAD_PROMPT=0
export HUSKY=0 PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 ELECTRON_SKIP_BINARY_DOWNLOAD=1
corepack enable --install-directory "$bin"
export PATH=$bin:$PATH
[ -d .git ] || git init -q .
if [ "$substitute" = 1 ]; then
  node -e '
    const fs = require("fs");
    const p = JSON.parse(fs.readFileSync("package.json"));
    delete p.devDependencies["@lichtblick/eslint-plugin"];
    Object.assign((p.resolutions ??= {}), {
      "@lichtblick/tsconfig": "1.0.0",
      "@lichtblick/rosbag2-web": "1.0.0",
      "@lichtblick/rosbag2": "1.0.0",
      "flatbuffers_reflection": "0.0.7",
    });
    fs.writeFileSync("package.json", JSON.stringify(p, null, 2) + "\n");'
  export YARN_ENABLE_IMMUTABLE_INSTALLS=false
fi
yarn install >&2
if [ "$substitute" = 1 ]; then
  # tsconfig 1.0.0 says moduleResolution "node", which TypeScript 6 deprecates.
  base=node_modules/@lichtblick/tsconfig/base.json
  grep -q ignoreDeprecations "$base" ||
    sed -i 's|    "moduleResolution": "node",|    "moduleResolution": "node",\n    "ignoreDeprecations": "6.0",|' "$base"
fi
yarn web:build:prod >&2
echo "$src/web/.webpack"
