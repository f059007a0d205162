"""The built wheel carries the model and works outside the repository."""

from __future__ import annotations

import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_wheel_contains_models_and_makes_env_outside_repo(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    # No build isolation and no index: nothing is downloaded at test time.
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(dist),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = dist.glob("vbpsmc_gym-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "vbpsmc_gym/models/planar_arm.xml" in names
    assert "vbpsmc_gym/envs/arm.py" in names

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    # The new venv sees this venv's dependencies through a .pth file, not the repository.
    site = subprocess.run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [str(py), "-m", "pip", "install", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
    )
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    code = (
        "import gymnasium as gym, vbpsmc_gym, pathlib;"
        "from vbpsmc_gym.assets import model_path;"
        "assert 'site-packages' in vbpsmc_gym.__file__, vbpsmc_gym.__file__;"
        "p = model_path(); assert 'site-packages' in str(p), p;"
        "env = gym.make('VBPSMCArm-v0'); obs, _ = env.reset(seed=0);"
        "obs, *_ = env.step(env.action_space.sample()); print(obs.shape)"
    )
    out = subprocess.run(
        [str(py), "-c", code],
        cwd=outside,
        check=True,
        capture_output=True,
        text=True,
        env={"PATH": "/usr/bin:/bin", "MUJOCO_GL": "egl", "HOME": str(tmp_path)},
    )
    assert out.stdout.strip() == "(14,)"
