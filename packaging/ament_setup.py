"""The setup() of every node directory as an ament_python package (colcon build).

The package is the node directory itself (``heli_plant_node/`` holds ``__init__.py`` and
``node.py``), so ``package_dir`` maps it to ``.`` and the setup script is kept out of the
installed package. Executables go to ``lib/<package>`` and the package is registered in the
ament index, which is where ``ros2 run <package> <executable>`` looks.
"""

from __future__ import annotations

from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py


class _BuildPy(build_py):
    """Leave setup.py out of the package (it sits in the package directory)."""

    def find_package_modules(self, package: str, package_dir: str) -> list[tuple[str, str, str]]:
        return [m for m in super().find_package_modules(package, package_dir) if m[1] != "setup"]


def setup_node_package(setup_file: str) -> None:
    """setup() for the package whose directory holds ``setup_file``."""
    package = Path(setup_file).resolve().parent.name
    setup(
        name=package,
        version="0.1.0",
        packages=[package],
        package_dir={package: "."},
        data_files=[("share/ament_index/resource_index/packages", [f"resource/{package}"]),
                    (f"share/{package}", ["package.xml"])],
        install_requires=["setuptools"],
        zip_safe=True,
        cmdclass={"build_py": _BuildPy},
        entry_points={"console_scripts": [f"{package} = {package}.node:console"]},
    )


LIBRARY_SCRIPTS = {"heli_sil": ["heli-sil = heli_sil.tools.cli:console",
                                "heli_recorder = heli_sil.ros.recorder:console",
                                "heli_foxglove_bridge = heli_sil.ros.foxglove_bridge:console"]}


def setup_library_package(setup_file: str, package_data: list[str]) -> None:
    """setup() for a library package (heli_core, heli_sil) whose code is a link beside it.

    ``ros_ws/src/<name>/`` holds the ament files and ``<name>``, a link to the repository's
    package, so the package's own directory stays free of setup files.
    """
    here = Path(setup_file).resolve().parent
    package = here.name
    setup(
        name=package,
        version="0.1.0",
        packages=find_packages(str(here), include=[package, f"{package}.*"]),
        package_dir={"": "."},  # colcon runs setup.py in this directory
        package_data={package: package_data},
        data_files=[("share/ament_index/resource_index/packages", [f"resource/{package}"]),
                    (f"share/{package}", ["package.xml"])],
        install_requires=["setuptools"],
        zip_safe=False,
        entry_points={"console_scripts": LIBRARY_SCRIPTS.get(package, [])},
    )
