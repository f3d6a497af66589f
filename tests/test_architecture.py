"""The layers and the one-place declarations: what derives from the graph contract, and what
adding a controller takes (one declaration and its law)."""

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from helpers import PACKAGES

from heli_core import law as laws
from heli_core.simulate import simulate
from heli_sil.contract import graph
from heli_sil.tools.orchestrator import RunRequest, derived_settings, graph_spec

ROOT = Path(__file__).resolve().parents[1]


def request(**kw):
    base = dict(controller="pid", mode="lockstep", seed=0, scenario_file=Path("x.yaml"),
                bag_dir=Path("b"), duration_s=None, domain_id=None, run_info="{}")
    return RunRequest(**{**base, **kw})


def test_derived_settings_follow_from_who_subscribes_what():
    spec = graph_spec(request(swap_to="nnpd", swap_at_s=3.0, foxglove_port=8765))
    counts = derived_settings(spec)
    # /joint_states: both controllers, the recorder, the bridge; /clock: the bridge alone (the
    # reference publishes the run at start, the recorder leaves /clock out); /voltages: plant,
    # recorder, bridge and the other controller's watch
    assert counts["heli_plant"] == {"min_subscribers": 4, "min_clock_subscribers": 1,
                                    "min_command_publishers": 2}
    assert counts["recorder"]["topics"] == ["/diagnostics", "/joint_states",
                                            "/nnpd/nn_voltages", "/reference", "/voltages",
                                            "/parameter_events"]
    # the writers the recorder must hear before it reads /joint_states (the plant's gate):
    # diagnostics from the plant and both controllers, commands from both controllers; the
    # parameter events come from every node, and none is waited for
    assert counts["recorder"]["min_publishers"] == [3, 1, 1, 1, 2, 0]
    assert counts["pid_controller"] == {"min_subscribers": 4, "min_nn_subscribers": 2}
    assert counts["reference"] == {"min_subscribers": 4}
    assert "/nnpd/nn_voltages" in spec.published()
    assert [d.name for d in spec.start_order()] == [
        "recorder", "foxglove_bridge", "reference", "pid_controller", "nnpd_controller",
        "heli_plant"]
    assert [d.name for d in spec.stop_order()][0] == "heli_plant"
    assert [d.name for d in spec.stop_order()][-1] == "recorder"


def test_a_users_controller_listens_to_joint_states_only():
    spec = graph_spec(request(controller="external", controller_cmd=["my_node"]))
    counts = derived_settings(spec)
    assert counts["reference"] == {"min_subscribers": 1}  # the recorder alone
    assert counts["heli_plant"]["min_subscribers"] == 2
    assert counts["external_controller"] == {}  # a user's controller has its own rules
    assert "/nnpd/nn_voltages" not in spec.published()


@dataclass(frozen=True)
class HoverLaw:
    """A third law for the test: the hover voltage and a P term on elevation."""

    hover_volts: float
    saturation_volts: float

    def initial(self, first_angles_rad, rng):
        return None

    def observe(self, state, angles_rad):
        return state

    def take_over(self, state, angles_rad, ref, volts_now):
        return state

    def step(self, state, angles_rad, ref, dt_s):
        v = self.hover_volts + 6.0 * (ref.pos[..., 0] - angles_rad[..., 0])
        volts = np.clip(np.stack([v, v], axis=-1), -self.saturation_volts,
                        self.saturation_volts)
        return state, laws.LawOutput(volts, np.zeros(np.shape(v)))

    def diagnostics(self, state):
        return {}


def test_a_third_controller_is_one_declaration_and_its_law(monkeypatch, paper):
    monkeypatch.setitem(laws.LAWS, "hover", lambda d, s: HoverLaw(
        float(d.lqr.trim_volts[0]), s.saturation_volts))
    monkeypatch.setitem(graph.CONTROLLERS, "hover", graph.controller_decl("hover"))
    # the law runs through the one controller interface
    traj = simulate(paper, "hover", duration_s=3.0)
    assert np.all(np.isfinite(traj.angles_rad)) and traj.angles_rad[-1, 0] > np.deg2rad(-27)
    # and the graph derives everything else for its node
    spec = graph_spec(request(controller="hover", swap_to="pid", swap_at_s=5.0))
    names = [d.name for d in spec.start_order()]
    assert names == ["recorder", "reference", "hover_controller", "pid_controller",
                     "heli_plant"]
    assert spec.controllers()[0].executable == "hover_controller_node"
    assert derived_settings(spec)["hover_controller"]["min_subscribers"] == 3
    from heli_sil.ros.swap import controller_nodes
    assert "hover_controller" in controller_nodes()
    assert graph.controller_decl("hover").parameters[:2] == ("lqr.", "hover.")


def test_the_docs_topic_table_is_the_contracts():
    text = (ROOT / "docs" / "graph.md").read_text()
    assert graph.topic_table_markdown() in text, (
        "docs/graph.md: paste heli_sil.contract.graph.topic_table_markdown()")
    assert "keep-last 10 " not in text and "keep-last 10," not in text
    contract = (ROOT / "docs" / "controller_contract.md").read_text()
    assert f"keep-last {graph.QOS_DEPTH}" in contract


@pytest.mark.parametrize("layer", ["heli_core", "heli_sil.contract", "heli_sil.evaluation",
                                   "heli_sil.tools", "heli_sil.tools.cli"])
def test_the_pure_layers_load_no_rclpy(layer):
    """The tools reach rclpy only through the ROS glue, when a command needs it."""
    import importlib
    import pkgutil
    package = importlib.import_module(layer)
    modules = [m.name for m in pkgutil.iter_modules(package.__path__, f"{layer}.")
               if not m.name.endswith(".__main__")]  # that one runs the CLI
    code = ("import importlib, sys\n"
            f"for m in {modules!r}: importlib.import_module(m)\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')]\n"
            "print(bad); sys.exit(1 if bad else 0)\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


# the same role in sibling packages: every package has these, every node package its node
SAME_ROLE = {"__init__", "__main__", "setup", "node"}


def test_no_two_product_modules_share_a_name():
    """A module's name tells its room: a newcomer never finds two ``session.py`` files.

    The CLI's modules are named for their subcommand groups (``heli-sil bench``, ``graph``,
    ...), so they are left out; a package's name counts as a module's.
    """
    seen: dict[str, list[str]] = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            rel = path.relative_to(ROOT)
            if "cli" in rel.parts or path.stem in SAME_ROLE:
                continue
            seen.setdefault(path.stem, []).append(str(rel))
        for path in (ROOT / package).rglob("__init__.py"):
            if path.parent != ROOT / package:
                seen.setdefault(path.parent.name, []).append(str(path.parent.relative_to(ROOT)))
    shared = {name: places for name, places in seen.items() if len(places) > 1}
    assert shared == {}


MODULE_LINES = 400  # issue 23, point 7: a module stays readable in one sitting


def test_no_module_is_over_400_lines():
    """Product and tests alike: a longer module is split by responsibility, not at a line."""
    long = {str(path.relative_to(ROOT)): n
            for package in (*PACKAGES, "tests") for path in sorted((ROOT / package).rglob("*.py"))
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > MODULE_LINES}
    assert long == {}, f"modules over {MODULE_LINES} lines: {long}"


# the node shells (docs/architecture.md, "Node shells"): the four node packages, and the
# shared shells in heli_sil.ros behind the controllers' packages and the recorder and bridge
SHARED_SHELLS = ("heli_sil/ros/controller_node.py", "heli_sil/ros/recorder.py",
                 "heli_sil/ros/foxglove_bridge.py")
SHELL_LINES = 150


def test_every_declared_node_is_a_console_script_whose_module_is_a_thin_shell():
    import importlib
    import tomllib
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    shells = set(SHARED_SHELLS)
    for decl in graph.NODES.values():
        assert decl.executable in scripts, f"{decl.name}: {decl.executable} is no console script"
        module, _, attribute = scripts[decl.executable].partition(":")
        assert attribute == "console" and callable(importlib.import_module(module).console)
        shells.add(module.replace(".", "/") + ".py")
    long = {s: n for s in sorted(shells)
            if (n := len((ROOT / s).read_text().splitlines())) >= SHELL_LINES}
    assert long == {}, f"node shells of {SHELL_LINES} lines or more: {long}"
