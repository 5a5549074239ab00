import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import fmu_harness  # noqa: E402


@pytest.fixture(scope="session", autouse=True)
def _cleanup_unzipped():
    yield
    fmu_harness.cleanup()


def require_fmu(unit: str) -> Path:
    """Path of a unit's FMU, or a test failure that names the unit and says how to build it."""
    try:
        return fmu_harness.fmu_path(unit)
    except FileNotFoundError as e:
        pytest.fail(str(e), pytrace=False)


def require_fmus(*units: str) -> None:
    """require_fmu for each of these units."""
    for unit in units:
        require_fmu(unit)
