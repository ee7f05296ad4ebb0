"""Shared fixtures (root conftest: also seen by the *_test.py files inside the packages): one anny
build and one body per identity for the whole test run.

anny's first build takes about a minute (its cache lives in $ANNY_CACHE_DIR); bodies are
cached in $HUMOS_SIM_CACHE_DIR. Both are built at most once per test session here.
"""

from __future__ import annotations

import os

import pytest
import torch

from humos_sim.body import load_body


def _cuda_available() -> bool:
    return torch.cuda.is_available()


def pytest_configure(config):
    # Offscreen rendering (report video, mjcf pictures) needs a headless GL backend chosen
    # before mujoco is first imported; EGL works on CPU (Mesa) and on NVIDIA GPUs.
    os.environ.setdefault("MUJOCO_GL", "egl")


def pytest_collection_modifyitems(config, items):
    if _cuda_available():
        return
    skip = pytest.mark.skip(reason="needs a CUDA device")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip)


@pytest.fixture(scope="session")
def adult_male_body():
    return load_body("adult-male")


@pytest.fixture(scope="session")
def adult_male_body_low():
    return load_body("adult-male", "low")
