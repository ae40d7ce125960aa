#!/usr/bin/env bash
# Runs draw_bench.mjs (the dashboard chart's drawing time in Chromium) with
# playwright-core installed from the committed lockfile, as the browser test
# does.
#
#   tests/web/run_draw_bench.sh [WORKDIR] [-- extra draw_bench.mjs flags]
#
# WORKDIR defaults to build/tests/web (shared with ctest's web.dashboard).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
work=${1:-$root/build/tests/web}
shift || true
[ "${1:-}" = "--" ] && shift
chromium=${SPIKEFLY_CHROMIUM:-/usr/bin/chromium}
if [ ! -x "$chromium" ]; then echo "no chromium at $chromium (scripts/install-deps.sh installs it)"; exit 1; fi
if [ -z "${npm_config_cafile:-}" ] && [ -r /etc/ssl/certs/ca-certificates.crt ]; then
  export npm_config_cafile=/etc/ssl/certs/ca-certificates.crt
fi
mkdir -p "$work"
cp "$here/package.json" "$here/package-lock.json" "$here/draw_bench.mjs" "$work/"
if ! cmp -s "$here/package-lock.json" "$work/node_modules/.spikefly-lock" 2>/dev/null; then
  (cd "$work" && npm ci --no-audit --no-fund --loglevel=error)
  cp "$here/package-lock.json" "$work/node_modules/.spikefly-lock"
fi
cd "$work"
exec node draw_bench.mjs --web "$root/web" --chromium "$chromium" "$@"
