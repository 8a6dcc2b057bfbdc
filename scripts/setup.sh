#!/usr/bin/env bash
# Idempotent set-up: Debian packages, .venv, the project and its dependencies.
# Re-runs in seconds when nothing changed: the venv carries a stamp keyed on the
# dependency files (pyproject.toml and this script).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-python3.11}"
VENV=".venv"
STAMP="$VENV/.shelfmate-deps"
APT_PACKAGES=(espeak-ng libespeak-ng1 libusb-1.0-0 chromium)

missing_apt() {
    local pkg
    for pkg in "${APT_PACKAGES[@]}"; do
        dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || echo "$pkg"
    done
}

install_apt() {
    local missing
    missing="$(missing_apt | tr '\n' ' ')"
    [ -z "${missing// /}" ] && return 0
    if [ "$(id -u)" != "0" ]; then
        echo "shelfmate needs Debian packages that are missing: $missing" >&2
        echo "run: sudo apt-get update && sudo apt-get install -y $missing" >&2
        exit 1
    fi
    echo "setup: installing Debian packages: $missing"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
}

deps_hash() {
    cat pyproject.toml scripts/setup.sh | sha256sum | cut -d' ' -f1
}

install_python() {
    if [ ! -x "$VENV/bin/python" ]; then
        command -v "$PYTHON" >/dev/null || { echo "shelfmate needs $PYTHON (Python 3.11)" >&2; exit 1; }
        echo "setup: creating $VENV"
        "$PYTHON" -m venv "$VENV"
    fi
    "$VENV/bin/python" -m pip install -q --upgrade pip setuptools wheel
    # llama-cpp-python compiles from source. The native build enables AMX kernels
    # that segfault on this CPU at the first evaluation, so build it portable.
    # pip keeps the built wheel in its cache: the next set-up reuses it.
    echo "setup: installing Python dependencies (the first time builds llama.cpp: 6-8 min)"
    CMAKE_ARGS="-DGGML_NATIVE=OFF -DLLAVA_BUILD=OFF" \
        "$VENV/bin/python" -m pip install -q -e ".[dev]"
}

install_apt
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$(deps_hash)" ]; then
    exit 0
fi
install_python
deps_hash > "$STAMP"
echo "setup: done"
