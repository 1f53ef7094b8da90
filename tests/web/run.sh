#!/usr/bin/env bash
# The web tests: installs what is missing (Debian chromium, npm packages), builds the page
# (`cargo xtask web`), then runs the Node bit-exactness test and the headless Chromium test.
# Exits non-zero on any failure. Run from anywhere.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"

if [ ! -x /usr/bin/chromium ]; then
  echo "== installing chromium (apt)"
  sudo_cmd=""
  if [ "$(id -u)" != 0 ]; then sudo_cmd="sudo"; fi
  $sudo_cmd apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq chromium
fi
if [ ! -d "$here/node_modules/playwright-core" ]; then
  echo "== npm ci"
  (cd "$here" && npm ci --no-audit --no-fund)
fi

echo "== cargo xtask web"
(cd "$root" && cargo xtask web)

echo "== node tests"
cd "$here"
node --test --test-concurrency=1 node_track.test.mjs chromium.test.mjs
echo "web tests: OK (screenshot: tests/web/out/screenshot.png)"
