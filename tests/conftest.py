"""Shared test set-up: headless rendering, before anything imports MuJoCo."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


import re
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests draw the same examples in every run (CI included), so that a failure is
# reproduced by running the tests again; `pytest --hypothesis-profile=explore` draws new ones.
settings.register_profile("repeatable", derandomize=True, database=None, print_blob=True)
settings.register_profile("explore", print_blob=True)
settings.load_profile("repeatable")


@pytest.fixture
def unlimited_model(tmp_path: Path) -> Path:
    """The arm's MJCF without actuator torque limits, so that a bad servo can diverge."""
    from vbpsmc_gym.assets import model_path

    xml, n = re.subn(r'<motor ctrlrange="[^"]*"/>', "", Path(model_path()).read_text())
    assert n == 2
    path = tmp_path / "unlimited.xml"
    path.write_text(xml)
    return path


@pytest.fixture
def sized_model(tmp_path: Path):
    """A factory: the arm's MJCF with MuJoCo's arena set by hand, ``<size memory=...>``."""
    from vbpsmc_gym.assets import model_path

    def make(memory: str) -> Path:
        xml = Path(model_path()).read_text()
        assert "<size" not in xml  # the shipped model lets MuJoCo size its arena
        path = tmp_path / f"memory_{memory}.xml"
        path.write_text(xml.replace("<statistic", f'<size memory="{memory}"/>\n  <statistic', 1))
        return path

    return make
