#!/usr/bin/env bash
# ctest entry of the dashboard's browser test: installs playwright-core from
# the committed lockfile into WORKDIR (npm ci, only when the lockfile changed)
# and runs dashboard_test.mjs against a real `spikefly serve`.
#
#   run_dashboard_test.sh SPIKEFLY_BIN WEB_DIR WORKDIR
#
# Exits 77 (ctest: skipped) only when chromium is absent;
# scripts/install-deps.sh installs it, so CI runs the test.
set -euo pipefail
spikefly=$1 web=$2 work=$3
here=$(cd "$(dirname "$0")" && pwd)
chromium=${SPIKEFLY_CHROMIUM:-/usr/bin/chromium}
if [ ! -x "$chromium" ]; then
  echo "SKIPPED: no chromium at $chromium (scripts/install-deps.sh installs it; SPIKEFLY_CHROMIUM= to point elsewhere)"
  exit 77
fi
# npm trusts the system's CA store (where a machine's own CAs, e.g. of an
# egress proxy, are installed), not only the roots bundled with Node.js.
if [ -z "${npm_config_cafile:-}" ] && [ -r /etc/ssl/certs/ca-certificates.crt ]; then
  export npm_config_cafile=/etc/ssl/certs/ca-certificates.crt
fi
mkdir -p "$work"
cp "$here/package.json" "$here/package-lock.json" "$here/dashboard_test.mjs" "$work/"
if ! cmp -s "$here/package-lock.json" "$work/node_modules/.spikefly-lock" 2>/dev/null; then
  (cd "$work" && npm ci --no-audit --no-fund --loglevel=error)
  cp "$here/package-lock.json" "$work/node_modules/.spikefly-lock"
fi
cd "$work"
exec node dashboard_test.mjs --spikefly "$spikefly" --web "$web" --out "$work" --chromium "$chromium"
