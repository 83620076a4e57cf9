#!/usr/bin/env bash
# Installs Debian's chromium for the frame browser's test (tests/test_workflow.py) when it is
# missing: with apt, as root or through sudo. Prints the browser's path.
set -euo pipefail
if ! command -v chromium >/dev/null; then
    echo "browser: chromium is missing; installing it with apt" >&2
    sudo_cmd=""
    [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
    $sudo_cmd apt-get update -qq >&2
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends chromium >&2
fi
command -v chromium
