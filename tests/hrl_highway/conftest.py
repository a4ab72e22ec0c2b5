"""A smoke run of the whole pipeline, shared by the pipeline, shipping and video tests."""

from __future__ import annotations

import pytest

from hrl_highway.cli import main


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("runs")
    assert main(["train-all", "--profile", "smoke", "--run-dir", str(run_dir), "--no-progress"]) == 0
    return run_dir
