#!/usr/bin/env bash
# Installs Debian's chromium for the Meshcat browser test when it is missing.
# Needs root and apt-get; otherwise it says so and the browser test skips
# (CI sets SCILC_REQUIRE_BROWSER=1, which turns that skip into a failure).
set -u
if command -v chromium >/dev/null 2>&1; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "ensure-chromium: chromium missing and cannot apt-get install it; the browser test will skip" >&2
  exit 0
fi
echo "ensure-chromium: installing Debian's chromium" >&2
apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
