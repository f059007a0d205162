"""The docs site builds without a warning, and README.md is a short front page whose links hold.

The build is ``make docs``'s (``python -m sphinx -W --keep-going -b html docs out/docs``) on one
process, into a temporary folder.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
# [text](target) and ![alt](target), the target up to whitespace or ")"; code spans removed first.
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
CODE = re.compile(r"```.*?```|`[^`]*`", re.DOTALL)
# One build, in one worker of ``make test``'s pytest-xdist (--dist loadgroup).
pytestmark = pytest.mark.xdist_group("docs")


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    for module in ("sphinx", "myst_parser", "furo"):
        pytest.importorskip(module)
    out = tmp_path_factory.mktemp("docs")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-j", "1", "-q"]
    done = subprocess.run(
        [*command, "-b", "html", "docs", str(out / "html")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, f"sphinx failed:\n{done.stdout}\n{done.stderr}"
    return out / "html"


def page(site: Path, name: str) -> str:
    path = site / name
    assert path.is_file(), f"{name} was not built"
    return path.read_text(encoding="utf-8")


def test_the_site_builds_with_its_pages(site: Path) -> None:
    index = page(site, "index.html")
    for name in ("install", "quickstart", "env", "servos", "comparison", "paper", "training"):
        assert f'href="{name}.html"' in index, f"{name} is not in the index's toctree"
    for name in ("speed", "extending", "servo_shield", "vbpsmc_strict", "baselines", "distributed"):
        page(site, f"{name}.html")


def test_the_env_page_is_the_env_docstring(site: Path) -> None:
    html = page(site, "env.html")
    assert "VBPSMCArmEnv" in html
    for section in ("Action Space", "Observation Space", "Rewards", "Episode End", "Arguments"):
        assert section in html, section
    assert "skip_parked_collisions" in html  # the last argument documented


def test_the_api_reference_comes_from_the_docstrings(site: Path) -> None:
    html = page(site, "api.html")
    for name in (
        "envs.arm.VBPSMCArmEnv",
        "envs.vector.VBPSMCArmVectorEnv",
        "servos.vbpsmc.VBPSMC",
        "servo_shield.ServoShield",
        "faults.apply_faults",
        "sb3.make_sb3_vec_env",
    ):
        assert f'id="vbpsmc_gym.{name}"' in html, name


def test_the_equations_are_rendered_as_mathjax(site: Path) -> None:
    html = page(site, "servos.html")
    assert 'class="math notranslate nohighlight"' in html
    assert "mathjax" in html.lower()  # the script that renders them
    for tag in ("28a", "28e", "29a", "34b"):
        assert f"\\tag{{{tag}}}" in html, tag


def test_the_training_page_names_the_logged_scalars_and_rl_zoo3(site: Path) -> None:
    html = page(site, "training.html")
    for scalar in ("safety/episode_cost", "safety/time_over_speed_limit", "lagrangian/lambda"):
        assert scalar in html, scalar
    assert "rl_zoo3.train" in html


def test_the_readme_is_a_front_page() -> None:
    lines = README.read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines"


def test_every_relative_link_of_the_readme_exists() -> None:
    text = CODE.sub("", README.read_text(encoding="utf-8"))
    targets = [target for target in LINK.findall(text) if not re.match(r"[a-z]+:|#", target)]
    assert "docs/install.md" in targets  # the pattern finds links at all
    missing = [t for t in targets if not (ROOT / t.split("#")[0]).exists()]
    assert not missing, f"README.md links to missing files: {missing}"
