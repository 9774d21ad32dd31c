"""The ROS 2 (ament_python) side of the packaging; pyproject.toml stays the one source.

``pip install .`` / ``pip install -e .`` (a PEP 517 build with setuptools >= 77, as
pyproject.toml's build-system asks) take every field from pyproject.toml; this file
only adds the files of the ament layout.

``colcon build`` runs ``python setup.py ...`` itself, with the setuptools of the
Python that runs colcon (Ubuntu 24.04's is 68), and that breaks on pyproject.toml
twice: setuptools < 77 refuses its SPDX licence string, and with setuptools >= 77
colcon cannot read back the parsed ``requires-python``.  So when this file is run
directly, pyproject.toml is read here and handed to setup() as plain keywords.
"""
import sys
from glob import glob
from pathlib import Path

import setuptools
from setuptools import setup
from setuptools.dist import Distribution

HERE = Path(__file__).resolve().parent
PACKAGE = "delta_ros"              # the ROS package name (package.xml)

# The ament layout: the package index marker, the manifest, the launch files and
# the `ros2 run delta_ros NAME` executables (lib/<package>).
DATA_FILES = [
    ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
    (f"share/{PACKAGE}", ["package.xml"]),
    (f"share/{PACKAGE}/launch", sorted(glob("launch/*.launch.py"))),
    (f"lib/{PACKAGE}", sorted(glob("scripts/*"))),
]


def _pep517_build() -> bool:
    """True under pip / python -m build (they load setuptools' PEP 517 backend)."""
    return "setuptools.build_meta" in sys.modules


class _WithoutPyproject(Distribution):
    """A Distribution that does not read pyproject.toml (its fields come as keywords)."""

    def _get_project_config_files(self, filenames):
        inifiles, _ = super()._get_project_config_files(filenames)
        return inifiles, []


def pyproject_keywords(path: Path = HERE / "pyproject.toml") -> dict:
    """setup() keywords equal to pyproject.toml's [project] and [tool.setuptools]."""
    import tomllib
    with open(path, "rb") as f:
        data = tomllib.load(f)
    project, tool = data["project"], data.get("tool", {}).get("setuptools", {})
    find = tool.get("packages", {}).get("find", {})
    return dict(
        name=project["name"], version=project["version"], description=project["description"],
        license=project["license"], python_requires=project["requires-python"],
        install_requires=project.get("dependencies", []),
        extras_require=project.get("optional-dependencies", {}),
        entry_points={"console_scripts": [f"{k} = {v}" for k, v in project.get("scripts", {}).items()]},
        packages=setuptools.find_packages(where=str(path.parent), include=find.get("include", ["*"])),
        package_data=tool.get("package-data", {}),
        distclass=_WithoutPyproject,
    )


if __name__ == "__main__":
    setup(data_files=DATA_FILES, **({} if _pep517_build() else pyproject_keywords()))
