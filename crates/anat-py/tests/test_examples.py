"""examples/analysis.py (the paper's figures from Python) runs headless and
writes its PNGs and summary into the directory it is given."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from conftest import ROOT

EXPECTED = [
    "fig_joints.png", "fig_joint_errors.png", "fig_workspace.png", "fig_torques.png",
    "ideal_joints.png", "ideal_joint_errors.png", "ideal_workspace.png", "ideal_torques.png",
    "sliding.png", "compare_controllers.png", "mismatch.png", "summary.csv",
]


def test_analysis_script(tmp_path) -> None:
    pytest.importorskip("matplotlib")
    script = ROOT / "examples" / "analysis.py"
    # The output directory from the environment (an argument would win over it).
    env = dict(os.environ, MPLBACKEND="Agg", ANAT_PY_OUT=str(tmp_path / "out"))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=900,
                       env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-4000:]
    for name in EXPECTED:
        p = tmp_path / "out" / name
        assert p.is_file() and p.stat().st_size > 500, name
        if name.endswith(".png"):
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not (tmp_path / "out" / "py").exists()  # not the default out/py/
    with open(tmp_path / "out" / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["controller"] for r in rows} >= {"hierarchical", "pd_gravity", "slotine_li"}
