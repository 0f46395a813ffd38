"""Shared fixtures. Tests run from the repo root with the packages installed by `make setup`."""
import os

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture(scope="session")
def params():
    from amb_plant import load_parameters
    return load_parameters()
