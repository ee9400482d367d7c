"""The type stubs (python/anat/_anat.pyi, py.typed) agree with the runtime."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from conftest import ROOT


def mypy(tmp_path, *args: str) -> subprocess.CompletedProcess[str]:
    pytest.importorskip("mypy")
    env = dict(os.environ, MYPY_CACHE_DIR=str(tmp_path / "mypy_cache"))
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=600,
                          env=env, cwd=tmp_path)


def test_stubtest(tmp_path) -> None:
    r = mypy(tmp_path, "mypy.stubtest", "anat")
    assert r.returncode == 0, r.stdout + r.stderr


def test_package_and_example_type_check(tmp_path) -> None:
    """The Python layer passes mypy --strict against the stubs; the example uses the API as typed."""
    r = mypy(tmp_path, "mypy", "--strict", "-p", "anat")
    assert r.returncode == 0, r.stdout + r.stderr
    r = mypy(tmp_path, "mypy", str(ROOT / "examples" / "analysis.py"))
    assert r.returncode == 0, r.stdout + r.stderr


def test_package_is_typed() -> None:
    import importlib.resources as res

    assert res.files("anat").joinpath("py.typed").is_file()
    assert res.files("anat").joinpath("_anat.pyi").is_file()


def test_wheel_is_abi3() -> None:
    import anat._anat as ext

    assert ext.__file__.endswith(".abi3.so") or ext.__file__.endswith(".pyd")
