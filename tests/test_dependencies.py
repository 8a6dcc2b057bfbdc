"""The venv is exactly requirements.lock, and the lock is the one pyproject.toml makes.

`scripts/deps.py check` is what `make check` runs; these tests run it as `make check`
does, on the real files and on copies changed the way people change them.
"""

from __future__ import annotations

import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parent.parent
DEPS = ROOT / "scripts" / "deps.py"
LOCK = ROOT / "requirements.lock"
PYPROJECT = ROOT / "pyproject.toml"


def load_deps() -> ModuleType:
    spec = importlib.util.spec_from_file_location("deps", DEPS)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["deps"] = module
    spec.loader.exec_module(module)
    return module


def run_check(*args: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(DEPS), "check", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def pinned_version(name: str) -> str:
    match = re.search(rf"^{re.escape(name)}==(\S+)", LOCK.read_text(), re.MULTILINE)
    assert match, f"{name} is not in the lock"
    return match[1]


def test_the_venv_is_exactly_the_lock() -> None:
    r = run_check()
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""


def test_a_changed_range_in_pyproject_asks_for_make_lock(tmp_path: Path) -> None:
    pyproject = tmp_path / "pyproject.toml"
    pyproject.write_text(PYPROJECT.read_text().replace('"numpy>=1.26"', '"numpy>=99"'))
    r = run_check("--pyproject", pyproject)
    assert r.returncode == 1
    lines = r.stderr.splitlines()
    assert any("was not made from this pyproject.toml" in line for line in lines), r.stderr
    assert any(
        f"numpy>=99 but requirements.lock pins {pinned_version('numpy')}" in line for line in lines
    ), r.stderr
    assert all(line.endswith("run `make lock`") for line in lines), r.stderr


def test_a_new_dependency_without_a_relock_is_reported(tmp_path: Path) -> None:
    pyproject = tmp_path / "pyproject.toml"
    text = PYPROJECT.read_text().replace('"numpy>=1.26",', '"numpy>=1.26",\n    "pyfiglet>=1",')
    pyproject.write_text(text)
    r = run_check("--pyproject", pyproject)
    assert r.returncode == 1
    assert "asks for pyfiglet>=1 but requirements.lock has no pyfiglet" in r.stderr


def test_a_package_installed_in_another_version_than_locked_is_reported(
    tmp_path: Path,
) -> None:
    version = pinned_version("numpy")
    lock = tmp_path / "requirements.lock"
    lock.write_text(LOCK.read_text().replace(f"\nnumpy=={version} ", "\nnumpy==1.26.0 "))
    r = run_check("--lock", lock)
    assert r.returncode == 1
    assert f"numpy {version} installed, 1.26.0 locked" in r.stderr
    assert r.stderr.count("\n") == 1, r.stderr  # one problem, one line


def test_a_lock_with_a_second_cv2_provider_is_refused(tmp_path: Path) -> None:
    lock = tmp_path / "requirements.lock"
    lock.write_text(LOCK.read_text() + "opencv-python==5.1.0.95 \\\n    --hash=sha256:" + "0" * 64)
    r = run_check("--lock", lock)
    assert r.returncode == 1
    assert "2 packages that provide cv2 (opencv-python, opencv-python-headless)" in r.stderr


def test_a_pin_without_a_hash_is_refused(tmp_path: Path) -> None:
    lock = tmp_path / "requirements.lock"
    text = LOCK.read_text()
    start = text.index("\ntqdm==") + 1
    end = text.index("\n", text.index("# via", start))
    lock.write_text(text[:start] + f"tqdm=={pinned_version('tqdm')}\n" + text[end + 1 :])
    r = run_check("--lock", lock)
    assert r.returncode == 1
    assert "pins without a hash: tqdm" in r.stderr


def test_the_lock_and_the_venv_have_one_cv2_provider_the_headless_one() -> None:
    deps = load_deps()
    pins = deps.read_pins(LOCK.read_text())
    assert deps.CV2_PROVIDERS & set(pins) == {"opencv-python-headless"}
    assert deps.installed_cv2_providers() == ["opencv-python-headless"]


def test_the_tools_that_judge_the_code_are_locked() -> None:
    pins = load_deps().read_pins(LOCK.read_text())
    for tool in ("ruff", "mypy", "pytest", "import-linter", "playwright", "schemathesis", "uv"):
        assert tool in pins, f"{tool} is not in the lock"
        assert pins[tool].hashes


def test_the_fingerprint_ignores_order_but_not_ranges(tmp_path: Path) -> None:
    deps = load_deps()
    overrides = ROOT / "scripts" / "lock-overrides.txt"
    text = PYPROJECT.read_text()
    swapped = tmp_path / "swapped.toml"
    numpy, pybullet = '"numpy>=1.26",', '"pybullet==3.2.7",'
    swapped.write_text(text.replace(f"{numpy}\n    {pybullet}", f"{pybullet}\n    {numpy}"))
    bumped = tmp_path / "bumped.toml"
    bumped.write_text(text.replace('"pybullet==3.2.7"', '"pybullet==3.2.8"'))
    assert swapped.read_text() != text
    assert deps.fingerprint(swapped, overrides) == deps.fingerprint(PYPROJECT, overrides)
    assert deps.fingerprint(bumped, overrides) != deps.fingerprint(PYPROJECT, overrides)
