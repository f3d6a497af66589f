import numpy as np
import pytest

from heli_core.model import Rig
from heli_core.params import load_parameter_set
from heli_core.scenario import load_scenario


@pytest.fixture(scope="session")
def params():
    return load_parameter_set("quanser_body_heavy").params


@pytest.fixture(scope="session")
def rig(params):
    # a disturbance mass on, so its terms are exercised too
    return Rig.from_params(params, added_mass_kg=0.05)


@pytest.fixture(scope="session")
def paper():
    return load_scenario()


@pytest.fixture
def held_domain():
    """A ROS domain held (flock) for the whole test: nodes a test starts by hand take no lease
    themselves, and another run (a second suite, a user's graph) must not pick it meanwhile."""
    from heli_sil.tools.orchestrator import DomainLease
    lease = DomainLease()
    yield lease.domain_id
    lease.release()


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def pytest_runtest_logreport(report):
    """A rerun test passed in the end, but why it failed first must not be lost: print it."""
    if report.outcome == "rerun" and report.longrepr is not None:
        lines = report.longreprtext.splitlines()
        print(f"\n--- {report.nodeid} failed before its rerun (last 40 lines) ---\n"
              + "\n".join(lines[-40:]), flush=True)
