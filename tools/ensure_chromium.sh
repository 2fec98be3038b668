#!/usr/bin/env bash
# Install Debian's Chromium and its WebDriver for the report's browser tests (tests/media/test_report.py).
# Idempotent; never fails the build: when it cannot install, it says why and the tests skip.
set -u
if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then
    exit 0
fi
if [ "$(id -u)" != "0" ]; then
    echo "ensure_chromium: not root; install chromium and chromium-driver to run the browser tests"
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "ensure_chromium: no apt-get; install chromium and chromedriver to run the browser tests"
    exit 0
fi
echo "ensure_chromium: installing chromium and chromium-driver (once)"
if ! (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver); then
    echo "ensure_chromium: apt-get failed; the browser tests will be skipped"
fi
exit 0
