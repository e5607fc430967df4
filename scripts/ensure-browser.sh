#!/bin/sh
# Make Debian's headless chromium available for tests/test_browser.py.
# Quiet and idempotent; never fails the build: without root or network the browser test skips
# with its reason instead.
if command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1; then
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "ensure-browser: apt-get not found; tests/test_browser.py will skip" >&2
    exit 0
fi
SUDO=""
if [ "$(id -u)" != "0" ]; then
    if command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
        SUDO="sudo -n"
    else
        echo "ensure-browser: not root and no passwordless sudo; tests/test_browser.py will skip" >&2
        exit 0
    fi
fi
export DEBIAN_FRONTEND=noninteractive
if ! { $SUDO apt-get update -qq >/dev/null 2>&1 && \
       $SUDO apt-get install -y -qq --no-install-recommends chromium >/dev/null 2>&1; }; then
    echo "ensure-browser: could not install chromium with apt-get; tests/test_browser.py will skip" >&2
fi
exit 0
