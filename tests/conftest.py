
import numpy as np
import pytest

from heli_core.model import Rig
from heli_core.params import load_parameter_set
from heli_core.scenario import load_scenario
from heli_sil.tools.accounting import own_cpu_s


@pytest.fixture(scope="session", autouse=True)
def ros_env():
    """Every test, and every process it starts, finds ROS participants on this machine only
    (a graph's nodes get it from heli_sil.ros.dds.graph_env; this is the test side's)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        # the suite's own inspection tools keep its priority: at niceness 10 beside the other
        # worker's graphs their fixed waits would race (test_scheduling tests the yielding)
        mp.setenv("HELI_SIL_INSPECTION_NICE", "0")
        yield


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


# CPU per test: where the suite's time goes (it is CPU-bound on 2 cores). Own CPU plus that of
# every process it started and waited for (a graph's nodes, through their orchestrator).
# A module's shared graph is counted in its first test.
_CPU_START: dict[str, float] = {}
_CPU_BY_TEST: list[tuple[float, str]] = []


def pytest_runtest_setup(item):
    _CPU_START[item.nodeid] = own_cpu_s()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    if call.when == "teardown" and item.nodeid in _CPU_START:
        outcome.get_result().user_properties.append(
            ("cpu_s", own_cpu_s() - _CPU_START.pop(item.nodeid)))


def pytest_runtest_logreport(report):
    """A rerun test passed in the end, but why it failed first must not be lost: print it."""
    if report.outcome == "rerun" and report.longrepr is not None:
        lines = report.longreprtext.splitlines()
        print(f"\n--- {report.nodeid} failed before its rerun (last 40 lines) ---\n"
              + "\n".join(lines[-40:]), flush=True)
    if report.when == "teardown":
        _CPU_BY_TEST.extend((v, report.nodeid) for k, v in report.user_properties
                            if k == "cpu_s")


def pytest_terminal_summary(terminalreporter):
    if not _CPU_BY_TEST:
        return
    total = sum(c for c, _ in _CPU_BY_TEST)
    terminalreporter.section(f"CPU per test: {total:.0f} s in all; the 15 largest")
    for cpu, nodeid in sorted(_CPU_BY_TEST, reverse=True)[:15]:
        terminalreporter.write_line(f"{cpu:7.1f} s  {nodeid}")
    by_file: dict[str, float] = {}
    for cpu, nodeid in _CPU_BY_TEST:  # --dist loadfile: a file is one worker's share
        by_file[nodeid.split("::")[0]] = by_file.get(nodeid.split("::")[0], 0.0) + cpu
    terminalreporter.section("CPU per test file: the 20 largest")
    for name, cpu in sorted(by_file.items(), key=lambda item: -item[1])[:20]:
        terminalreporter.write_line(f"{cpu:7.1f} s  {name}")
