"""The package as a user installs it: a wheel built from the repository carries the profiles, the indicator
table and every shipped policy, builds without warnings, and finds its files outside the checkout; one version,
written in ``hrl_highway/__init__.py``."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import hrl_highway
from hrl_highway.cli import main
from hrl_highway.config import available_profiles, profiles_dir

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    tomllib = pytest.importorskip("tomli")

REPO = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
#: A Python warning as a build prints it: ``.../_apply_pyprojecttoml.py:82: SetuptoolsDeprecationWarning: ...``
WARNING_LINE = re.compile(r"[a-z]Warning: ")


def _repository_files() -> list[str]:
    """The files a clone of the checkout would have, with the work not yet committed (tracked and untracked,
    less what git ignores: .venv, runs, build, egg-info...)."""
    try:
        listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"], cwd=REPO,
                                check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout: the wheel is built from the files git lists")
    return [name for name in listed.decode().split("\0") if name and (REPO / name).is_file()]


def _setuptools_builds_here() -> bool:
    """Whether the test's venv has the build backend ``pyproject.toml`` asks for (then no isolated build env is
    made, which would ask the package index for setuptools)."""
    try:
        import setuptools
    except ImportError:
        return False
    minimum = re.search(r"setuptools>=(\d+)", " ".join(PYPROJECT["build-system"]["requires"]))
    return int(setuptools.__version__.split(".")[0]) >= int(minimum.group(1) if minimum else 0)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> tuple[Path, str]:
    """A wheel built as ``pip wheel . --no-deps`` from a copy of the checkout (a build in the checkout itself
    would write build/ there, whose leftovers of an earlier build end up in the next wheel), and the build's
    output."""
    source = tmp_path_factory.mktemp("source")
    for name in _repository_files():
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, source / name)
    out = tmp_path_factory.mktemp("wheelhouse")
    command = [sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "--disable-pip-version-check",
               "-w", str(out)]
    if _setuptools_builds_here():
        command.append("--no-build-isolation")
    build = subprocess.run(command, capture_output=True, text=True, timeout=600)
    log = build.stdout + build.stderr
    assert build.returncode == 0, log
    (built,) = out.glob("hrl_highway-*.whl")
    return built, log


def _members(wheel_path: Path) -> set[str]:
    with zipfile.ZipFile(wheel_path) as archive:
        return {name for name in archive.namelist() if not name.endswith("/")}


def _metadata(wheel_path: Path) -> str:
    with zipfile.ZipFile(wheel_path) as archive:
        (name,) = [n for n in archive.namelist() if n.endswith(".dist-info/METADATA")]
        return archive.read(name).decode()


def _files_under(folder: Path) -> list[Path]:
    return [p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc"]


def test_the_build_prints_no_warnings(wheel):
    _, log = wheel
    assert not [line for line in log.splitlines() if WARNING_LINE.search(line)], log


def test_the_wheel_carries_the_profiles_the_indicator_table_and_every_shipped_policy(wheel):
    members = _members(wheel[0])
    profiles = sorted((REPO / "configs").glob("*.yaml"))
    assert {p.stem for p in profiles} >= {"default", "paper", "smoke"}
    for profile in profiles:
        assert f"hrl_highway/configs/{profile.name}" in members
    assert "hrl_highway/envs/indicators.csv" in members
    pretrained = _files_under(REPO / "hrl_highway" / "pretrained")
    assert {p.parent.name for p in pretrained} >= {"lane_keeping_left", "master", "flat"}
    for path in pretrained:
        assert path.relative_to(REPO).as_posix() in members
    # every module of the three folders and their subpackages, installed inside the package
    for folder, package in (("hrl_highway", "hrl_highway"), ("envs", "hrl_highway/envs"), ("agents", "hrl_highway/agents")):
        for module in (REPO / folder).rglob("*.py"):
            assert f"{package}/{module.relative_to(REPO / folder).as_posix()}" in members


def test_the_wheel_holds_the_package_only(wheel):
    outside = {name for name in _members(wheel[0])
               if not name.startswith("hrl_highway/") and not re.match(r"hrl_highway-[^/]+\.dist-info/", name)}
    assert not outside  # no tests, no top-level configs/envs/agents
    assert not [name for name in _members(wheel[0]) if "__pycache__" in name or name.endswith(".pyc")]


def test_the_metadata_holds_the_version_the_spdx_license_and_the_extras(wheel):
    metadata = _metadata(wheel[0])
    assert re.search(rf"^Version: {re.escape(hrl_highway.__version__)}$", metadata, re.M)
    assert re.search(r"^License-Expression: MIT$", metadata, re.M)
    assert re.search(r"^Provides-Extra: dev$", metadata, re.M)
    assert wheel[0].name.startswith(f"hrl_highway-{hrl_highway.__version__}-")


def test_the_version_is_written_in_one_place():
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "hrl_highway.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", hrl_highway.__version__)


def test_the_core_install_is_lean_and_the_license_an_spdx_string():
    project = PYPROJECT["project"]
    assert project["license"] == "MIT"
    heavy = ("ray", "optuna", "pytest", "ruff")  # optional parts go to extras
    core = [re.match(r"[A-Za-z0-9_.-]+", requirement).group(0).lower() for requirement in project["dependencies"]]
    assert not set(core) & set(heavy)
    assert "dev" in project["optional-dependencies"]


def test_version_option_prints_the_version(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"hrl-highway {hrl_highway.__version__}"


def test_help_lists_the_profiles_it_finds(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "400")  # one line, whatever the terminal
    with pytest.raises(SystemExit):
        main(["--help"])
    help_text = capsys.readouterr().out
    assert f"(--profile NAME): {', '.join(available_profiles())}, in " in help_text
    assert "smoke" in available_profiles()


def test_a_checkout_reads_the_repository_configs():
    assert profiles_dir() == REPO / "configs"
    assert available_profiles() == sorted(p.stem for p in (REPO / "configs").glob("*.yaml"))


def test_the_installed_wheel_finds_its_files_outside_the_checkout(wheel, tmp_path):
    """The wheel unpacked as pip installs a pure-Python wheel, imported from a folder outside the checkout
    (its dependencies from this venv): the profiles, the table and the policies come from the wheel."""
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel[0]) as archive:
        archive.extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    script = """
import json
import hrl_highway
from hrl_highway.config import available_profiles, load_config, profiles_dir
from hrl_highway.envs import indicators
from hrl_highway.agents.policy_store import pretrained_folder
config = load_config("smoke")
print(json.dumps({"package": hrl_highway.__file__, "profiles_dir": str(profiles_dir()),
                  "profiles": available_profiles(), "smoke_source": config.source,
                  "indicators": len(indicators.NAMES), "pretrained": str(pretrained_folder())}))
"""
    run = subprocess.run([sys.executable, "-c", script], cwd=elsewhere, capture_output=True, text=True, timeout=300,
                         env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert run.returncode == 0, run.stderr
    found = json.loads(run.stdout.strip().splitlines()[-1])
    assert Path(found["package"]) == site / "hrl_highway" / "__init__.py"
    assert Path(found["profiles_dir"]) == site / "hrl_highway" / "configs"
    assert found["profiles"] == available_profiles()
    assert found["smoke_source"] == "configs/smoke.yaml"  # as a checkout's run records it
    assert found["indicators"] == 26
    assert Path(found["pretrained"]) == site / "hrl_highway" / "pretrained"
    for path in _files_under(REPO / "hrl_highway" / "pretrained"):
        assert (site / path.relative_to(REPO)).is_file()
