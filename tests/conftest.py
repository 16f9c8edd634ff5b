"""Shared test set-up: every test runs in its own temporary directory.

MuJoCo writes MUJOCO_LOG.TXT into the working directory on warnings; running each test
in a fresh temporary directory keeps the checkout clean and the tests independent.

Rerun's Rust logger is set quiet as the CLI sets it (its own errors, such as a full disk,
are reported by qcar-mj in one line); it reads RUST_LOG once, when rerun is imported.
"""

import os

os.environ.setdefault("RUST_LOG", "off")

import pytest


@pytest.fixture(autouse=True)
def _run_in_tmp_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
