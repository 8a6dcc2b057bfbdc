#!/usr/bin/env bash
# Idempotent set-up: Debian packages, .venv, the project and its dependencies.
# The venv gets exactly requirements.lock (every package pinned with its hashes; pip
# resolves nothing), then the project itself, editable and without dependencies.
# Re-runs in seconds when nothing changed: the venv carries a stamp keyed on the lock,
# pyproject.toml, the overrides and this script, and is checked against the lock.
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

LOCK="requirements.lock"

deps_hash() {
    cat "$LOCK" pyproject.toml scripts/lock-overrides.txt scripts/setup.sh | sha256sum | cut -d' ' -f1
}

# The lock's block for one package (its pin line and hash lines), for the bootstrap.
lock_block() {
    awk -v pkg="$1" '
        /^[A-Za-z0-9]/ { keep = (index($0, pkg "==") == 1) }
        keep && !/^ *#/ { print }
    ' "$LOCK"
}

# pip, without the warnings this machine's pip.conf gives for every package its local
# file:// indexes do not hold (they mean "not here, ask the next index", nothing more).
pip_quiet() {
    "$VENV/bin/python" -m pip "$@" 2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
}

install_python() {
    if [ ! -x "$VENV/bin/python" ]; then
        command -v "$PYTHON" >/dev/null || { echo "shelfmate needs $PYTHON (Python 3.11)" >&2; exit 1; }
        echo "setup: creating $VENV"
        "$PYTHON" -m venv "$VENV"
    fi
    # First the lock's pip (the one the venv came with is too old for --build-constraint).
    lock_block pip > "$VENV/.pip.lock"
    pip_quiet install -q --require-hashes --no-deps -r "$VENV/.pip.lock"
    # llama-cpp-python compiles from source. The native build enables AMX kernels
    # that segfault on this CPU at the first evaluation, so build it portable; its
    # isolated build environment is constrained by the lock too. pip keeps the built
    # wheel in its cache: the next set-up reuses it.
    echo "setup: installing $LOCK (the first time builds llama.cpp: 6-8 min)"
    CMAKE_ARGS="-DGGML_NATIVE=OFF -DLLAVA_BUILD=OFF" \
        pip_quiet install -q --require-hashes --no-deps --build-constraint "$LOCK" -r "$LOCK"
    # What an earlier set-up installed and the lock no longer pins goes.
    local extras
    extras="$("$VENV/bin/python" scripts/deps.py extras)"
    if [ -n "$extras" ]; then
        echo "setup: removing packages the lock does not pin: $(echo $extras)"
        pip_quiet uninstall -q -y $extras
    fi
    # The project itself, built with the lock's setuptools.
    pip_quiet install -q --no-deps --no-build-isolation -e .
    "$VENV/bin/python" scripts/deps.py check --venv-only
}

install_apt
[ -f "$LOCK" ] || { echo "setup: $LOCK is missing: run \`make lock\`" >&2; exit 1; }
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$(deps_hash)" ] \
    && "$VENV/bin/python" scripts/deps.py check --venv-only 2>/dev/null; then
    exit 0
fi
install_python
deps_hash > "$STAMP"
echo "setup: done"
