import numpy as np
import pytest

from heli_core.model import Rig
from heli_core.params import load_parameter_set
from heli_core.scenario import load_scenario


@pytest.fixture(scope="session")
def params():
    return load_parameter_set("quanser_2007").params


@pytest.fixture(scope="session")
def rig(params):
    # a disturbance mass on, so its terms are exercised too
    return Rig.from_params(params, added_mass_kg=0.05)


@pytest.fixture(scope="session")
def paper():
    return load_scenario()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
