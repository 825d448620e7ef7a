import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture
def scenarios():
    """The workspace's shipped scenario files."""
    return ROOT / "scenarios"
