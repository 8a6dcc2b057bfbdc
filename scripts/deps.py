"""The locked dependencies: make the lock, check it, and check the venv against it.

``requirements.lock`` pins every package of the venv (the project's dependencies, its
dev tools and the installers themselves) to one version with its sha256 hashes. It is
made by ``uv pip compile`` from the ranges in ``pyproject.toml`` (its ``dev`` extra
included) and the overrides in ``scripts/lock-overrides.txt``; ``scripts/setup.sh``
installs exactly it and never resolves anything itself.

Usage (from the repository root, with the venv's Python)::

    python scripts/deps.py lock [--upgrade PKG ...] [--upgrade-all]   # make lock
    python scripts/deps.py check [--lock FILE] [--pyproject FILE]     # make check
    python scripts/deps.py check --venv-only                          # scripts/setup.sh
    python scripts/deps.py extras                                     # not in the lock
    python scripts/deps.py freeze                                     # name==version

``check`` fails with one line per problem, saying what to run, when:
  - the lock was not made from this pyproject.toml (its dependencies, extras,
    requires-python or the overrides changed since): run ``make lock``;
  - a requirement of pyproject.toml is not met by the version the lock pins;
  - a pinned package has no hash;
  - more than one package in the lock, or in the venv, provides ``cv2``;
  - a package in the venv is missing from the lock, missing from the venv, or has
    another version than the lock.

The lock is for CPython 3.11 on Linux x86_64 (manylinux_2_28), the only platform the
project's torch pin has a wheel for that pairs with its torchvision.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import subprocess
import sys
import tomllib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
LOCK = ROOT / "requirements.lock"
PYPROJECT = ROOT / "pyproject.toml"
OVERRIDES = ROOT / "scripts" / "lock-overrides.txt"
PROJECT = "shelfmate"
PYTHON_VERSION = "3.11"
PYTHON_PLATFORM = "x86_64-manylinux_2_28"
FINGERPRINT_PREFIX = "# shelfmate-lock-input: sha256="
# Distributions that install the `cv2` package: two in one venv overwrite each other's
# files, and which one wins depends on the install order.
CV2_PROVIDERS = frozenset(
    {
        "opencv-python",
        "opencv-python-headless",
        "opencv-contrib-python",
        "opencv-contrib-python-headless",
    }
)
_PIN = re.compile(r"^(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)==(?P<version>[^\s;\\]+)")


class LockError(Exception):
    """A problem with the lock or the venv; the message is one line that says what to do."""


@dataclass(frozen=True)
class Pin:
    """One pinned package of the lock."""

    name: str  # canonical (PEP 503) name
    version: str
    hashes: tuple[str, ...]


# --- reading ---------------------------------------------------------------------------


def read_pins(text: str) -> dict[str, Pin]:
    """The pins of a lock in ``uv pip compile --generate-hashes`` format, by canonical name."""
    pins: dict[str, Pin] = {}
    name, version = "", ""
    hashes: list[str] = []
    for raw in text.splitlines():
        line = raw.strip()
        match = _PIN.match(line)
        if match:
            if name:
                pins[name] = Pin(name, version, tuple(hashes))
            name = canonicalize_name(match["name"])
            version, hashes = match["version"], []
        elif line.startswith("--hash=") and name:
            hashes.append(line.removeprefix("--hash=").rstrip(" \\"))
    if name:
        pins[name] = Pin(name, version, tuple(hashes))
    return pins


def lock_inputs(pyproject: Path, overrides: Path) -> dict[str, object]:
    """Everything the lock is made from, in a canonical form."""
    project = tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]
    override_lines = [
        line.split("#", 1)[0].strip() for line in overrides.read_text(encoding="utf-8").splitlines()
    ]
    return {
        "requires-python": project.get("requires-python", ""),
        "dependencies": sorted(project.get("dependencies", [])),
        "optional-dependencies": {
            extra: sorted(reqs) for extra, reqs in project.get("optional-dependencies", {}).items()
        },
        "overrides": sorted(line for line in override_lines if line),
        "python": PYTHON_VERSION,
        "platform": PYTHON_PLATFORM,
    }


def fingerprint(pyproject: Path, overrides: Path) -> str:
    """sha256 of the lock's inputs: pyproject's requirements, the overrides, the target."""
    canonical = json.dumps(lock_inputs(pyproject, overrides), sort_keys=True)
    return hashlib.sha256(canonical.encode()).hexdigest()


def recorded_fingerprint(text: str) -> str | None:
    """The fingerprint line `make lock` wrote at the top of the lock, if any."""
    for line in text.splitlines():
        if line.startswith(FINGERPRINT_PREFIX):
            return line.removeprefix(FINGERPRINT_PREFIX).strip()
    return None


def direct_requirements(pyproject: Path) -> list[Requirement]:
    """The project's requirements and those of every extra (the lock includes `dev`)."""
    project = tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]
    texts = list(project.get("dependencies", []))
    for reqs in project.get("optional-dependencies", {}).values():
        texts.extend(reqs)
    return [Requirement(t) for t in texts]


def installed(exclude: Iterable[str] = (PROJECT,)) -> dict[str, str]:
    """The distributions of the running interpreter's environment: canonical name -> version."""
    skip = {canonicalize_name(n) for n in exclude}
    found: dict[str, str] = {}
    for dist in metadata.distributions():
        name = canonicalize_name(dist.metadata["Name"] or "")
        if name and name not in skip:
            found[name] = dist.version
    return found


def installed_cv2_providers() -> list[str]:
    """The installed distributions whose files include the top-level `cv2` package."""
    providers = set()
    for dist in metadata.distributions():
        files = dist.files or []
        if any(f.parts and f.parts[0] == "cv2" for f in files):
            providers.add(canonicalize_name(dist.metadata["Name"] or "?"))
    return sorted(providers)


# --- checks ----------------------------------------------------------------------------


def check_lock(text: str, pyproject: Path, overrides: Path) -> list[str]:
    """What is wrong with the lock itself, one line each (empty: nothing)."""
    pins = read_pins(text)
    if not pins:
        return [f"{LOCK.name} has no pinned packages: run `make lock`"]
    problems = []
    recorded = recorded_fingerprint(text)
    if recorded != fingerprint(pyproject, overrides):
        problems.append(
            f"{LOCK.name} was not made from this {pyproject.name} (dependencies, extras, "
            "requires-python or scripts/lock-overrides.txt changed): run `make lock`"
        )
    for req in direct_requirements(pyproject):
        if req.marker is not None and not req.marker.evaluate({"extra": "dev"}):
            continue
        pin = pins.get(canonicalize_name(req.name))
        if pin is None:
            problems.append(f"{pyproject.name} asks for {req} but {LOCK.name} has no {req.name}")
        elif not req.specifier.contains(Version(pin.version), prereleases=True):
            problems.append(
                f"{pyproject.name} asks for {req} but {LOCK.name} pins {pin.version}: "
                "run `make lock`"
            )
    unhashed = sorted(p.name for p in pins.values() if not p.hashes)
    if unhashed:
        problems.append(f"{LOCK.name} pins without a hash: {', '.join(unhashed)}: run `make lock`")
    cv2 = sorted(CV2_PROVIDERS & pins.keys())
    if len(cv2) > 1:
        problems.append(
            f"{LOCK.name} has {len(cv2)} packages that provide cv2 ({', '.join(cv2)}): keep "
            "opencv-python-headless only (scripts/lock-overrides.txt), then `make lock`"
        )
    return problems


def check_venv(text: str, have: dict[str, str], cv2_providers: Sequence[str]) -> list[str]:
    """How the venv differs from the lock, one line each (empty: it is the lock)."""
    pins = read_pins(text)
    fix = "run `make setup`"
    problems = []
    differ = [
        f"{name} {have[name]} installed, {pin.version} locked"
        for name, pin in sorted(pins.items())
        if name in have and Version(have[name]) != Version(pin.version)
    ]
    missing = sorted(set(pins) - set(have))
    extra = sorted(set(have) - set(pins))
    if differ:
        problems.append(f"the venv differs from {LOCK.name}: {'; '.join(differ)}: {fix}")
    if missing:
        problems.append(f"the venv lacks what {LOCK.name} pins: {', '.join(missing)}: {fix}")
    if extra:
        problems.append(
            f"the venv has packages {LOCK.name} does not pin: {', '.join(extra)}: {fix}"
        )
    if len(cv2_providers) > 1:
        problems.append(
            f"the venv has {len(cv2_providers)} cv2 providers ({', '.join(cv2_providers)}): {fix}"
        )
    return problems


# --- commands --------------------------------------------------------------------------


def cmd_check(lock: Path, pyproject: Path, overrides: Path, venv_only: bool) -> int:
    if not lock.is_file():
        print(f"deps: {lock.name} is missing: run `make lock`", file=sys.stderr)
        return 1
    text = lock.read_text(encoding="utf-8")
    problems = [] if venv_only else check_lock(text, pyproject, overrides)
    problems += check_venv(text, installed(), installed_cv2_providers())
    for problem in problems:
        print(f"deps: {problem}", file=sys.stderr)
    return 1 if problems else 0


def cmd_lock(upgrade: Sequence[str], upgrade_all: bool) -> int:
    """Run uv pip compile; pins already in the lock are kept unless asked to upgrade."""
    uv = Path(sys.executable).with_name("uv")
    args = [
        str(uv),
        "pip",
        "compile",
        str(PYPROJECT.relative_to(ROOT)),
        "--extra",
        "dev",
        "--generate-hashes",
        "--override",
        str(OVERRIDES.relative_to(ROOT)),
        "--python-version",
        PYTHON_VERSION,
        "--python-platform",
        PYTHON_PLATFORM,
        "--custom-compile-command",
        "make lock",
        "--quiet",
        "-o",
        str(LOCK.relative_to(ROOT)),
    ]
    if upgrade_all:
        args.append("--upgrade")
    for name in upgrade:
        args += ["--upgrade-package", name]
    result = subprocess.run(args, cwd=ROOT, check=False)
    if result.returncode != 0:
        print(f"deps: uv pip compile failed (exit {result.returncode})", file=sys.stderr)
        return result.returncode
    body = [
        line
        for line in LOCK.read_text(encoding="utf-8").splitlines()
        if not line.startswith(FINGERPRINT_PREFIX)
    ]
    stamp = FINGERPRINT_PREFIX + fingerprint(PYPROJECT, OVERRIDES)
    LOCK.write_text("\n".join([stamp, *body]) + "\n", encoding="utf-8")
    print(f"deps: wrote {LOCK.name} ({len(read_pins(LOCK.read_text()))} packages)")
    return 0


def cmd_extras(lock: Path) -> int:
    """Print the installed packages the lock does not pin (the set-up uninstalls them)."""
    pins = read_pins(lock.read_text(encoding="utf-8"))
    for name in sorted(set(installed()) - set(pins)):
        print(name)
    return 0


def cmd_freeze() -> int:
    for name, version in sorted(installed().items()):
        print(f"{name}=={version}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="deps.py", description=__doc__.split("\n", 1)[0])
    sub = parser.add_subparsers(dest="command", required=True)
    lock = sub.add_parser("lock", help="regenerate requirements.lock (make lock)")
    lock.add_argument("--upgrade", action="append", default=[], metavar="PKG")
    lock.add_argument("--upgrade-all", action="store_true")
    check = sub.add_parser("check", help="check the lock and the venv (make check)")
    check.add_argument("--lock", type=Path, default=LOCK)
    check.add_argument("--pyproject", type=Path, default=PYPROJECT)
    check.add_argument("--overrides", type=Path, default=OVERRIDES)
    check.add_argument("--venv-only", action="store_true", help="only the venv against the lock")
    sub.add_parser("extras", help="installed packages that the lock does not pin")
    sub.add_parser("freeze", help="the venv's packages as name==version, sorted")
    args = parser.parse_args(argv)
    if args.command == "lock":
        return cmd_lock(args.upgrade, args.upgrade_all)
    if args.command == "check":
        return cmd_check(args.lock, args.pyproject, args.overrides, args.venv_only)
    if args.command == "extras":
        return cmd_extras(LOCK)
    return cmd_freeze()


if __name__ == "__main__":
    sys.exit(main())
