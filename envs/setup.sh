#!/usr/bin/env bash
# Creates the project's virtual environment and installs the pinned stack.
# Usage: envs/setup.sh [VENV_DIR]   (default .venv)
# Open3D links against the system library libusb-1.0; it is installed with apt
# when missing (as root, or through sudo).
set -euo pipefail
venv=${1:-.venv}
here=$(cd "$(dirname "$0")/.." && pwd)

if ! PATH="$PATH:/sbin:/usr/sbin" ldconfig -p 2>/dev/null | grep 'libusb-1.0.so.0' >/dev/null; then
    echo "setup: libusb-1.0 (needed by Open3D) is missing; installing libusb-1.0-0 with apt"
    sudo_cmd=""
    [ "$(id -u)" -eq 0 ] || sudo_cmd="sudo"
    $sudo_cmd apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq libusb-1.0-0
fi

python=${PYTHON:-python3.11}
command -v "$python" >/dev/null || python=python3
if [ ! -x "$venv/bin/python" ]; then
    echo "setup: creating $venv with $($python --version)"
    "$python" -m venv "$venv"
fi
# pip warns once per package about this machine's absent local index folders; drop that noise only.
quiet() { "$@" 2>&1 | { grep -v "^WARNING: Location 'file:" || true; }; }
quiet "$venv/bin/python" -m pip install --quiet -r "$here/envs/requirements.txt" -r "$here/envs/requirements-dev.txt"
quiet "$venv/bin/python" -m pip install --quiet --no-deps -e "$here"
"$venv/bin/python" -c "import open3d, xdmap; print('setup: ok, open3d', open3d.__version__)"
