import os

os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from drake_homogame.config import load_scenario_text  # noqa: E402

CROSSING = """
agents:
  - {name: R1, start: [-3.5, -0.3, 0.0], goal: [3.0, 0.4]}
  - {name: R2, start: [1.3, -2.6, 2.0], goal: [-1.6, 2.9]}
  - {name: R3, start: [1.9, 3.0, -2.1], goal: [-1.3, -2.5]}
"""


@pytest.fixture
def crossing():
    """The default 3-robot crossing, as a fresh Scenario."""
    return load_scenario_text(CROSSING)
