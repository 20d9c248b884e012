#!/usr/bin/env bash
# Install Debian's chromium and chromium-driver (Selenium's driver for it) for the browser tests
# (viewer, plots, the app) when either is missing. Needs root (apt-get); does nothing when both are on the PATH.
# The two packages come from the same Debian source and are installed together, so their versions match.
set -euo pipefail
if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then
    exit 0
fi
if [ "$(id -u)" -ne 0 ]; then
    echo "install_browser.sh: chromium or chromedriver is missing; run as root or: sudo apt-get install -y chromium chromium-driver" >&2
    exit 1
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq chromium chromium-driver >/dev/null
