"""The type stubs (python/anat/_anat.pyi, py.typed) agree with the runtime."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_stubtest() -> None:
    pytest.importorskip("mypy")
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "anat"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr


def test_package_is_typed() -> None:
    import importlib.resources as res

    assert res.files("anat").joinpath("py.typed").is_file()
    assert res.files("anat").joinpath("_anat.pyi").is_file()


def test_wheel_is_abi3() -> None:
    import anat._anat as ext

    assert ext.__file__.endswith(".abi3.so") or ext.__file__.endswith(".pyd")
