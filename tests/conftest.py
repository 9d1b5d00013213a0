import math
from pathlib import Path

import numpy as np
import pytest

from smctune.plants import PLANTS

ROOT = Path(__file__).resolve().parents[1]
PAPER_X0 = [math.pi / 6, 0.0, math.pi / 9, 0.0, 0.0, 0.0]
TABLE2 = [14.8847, 0.9702, -9.0875, 0.9746, 0.9944, 2.4008, 0.0360, 0.1440, 5.2881, 0.5762]


@pytest.fixture(params=sorted(PLANTS))
def plant(request):
    return PLANTS[request.param]()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_states(plant, rng, count, scale=0.8):
    """Generic states, angles within +-scale rad and rates within +-2."""
    x = rng.uniform(-1, 1, (count, 2 * plant.n))
    x[:, 0::2] *= scale
    x[:, 1::2] *= 2.0
    return x


def assert_identical(a, b, row_a=slice(None), row_b=slice(None)):
    """Two SimResults (or the given candidate rows of them) are equal bit for bit."""
    np.testing.assert_array_equal(a.status[row_a], b.status[row_b])
    np.testing.assert_array_equal(a.t_fail[row_a], b.t_fail[row_b])
    for name in a.metrics:
        np.testing.assert_array_equal(a.metrics[name][row_a], b.metrics[name][row_b], err_msg=name)
