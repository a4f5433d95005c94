"""The five packages are well-formed ament_python packages (no build needed for these tests).

package.xml parses with catkin_pkg (the parser colcon uses: an invalid one makes colcon build
the package as plain Python, without the ament index entry), declares its dependencies by role
(axis_common <- hydraulic_plant, reference_gen, ppc_controller <- axis_tools: no package imports
a sibling or one above it), and covers what the code imports; setup.py / setup.cfg install the executables where ``ros2 run`` looks for them.
"""
from __future__ import annotations

import ast
import configparser
import runpy
from pathlib import Path

import pytest

from ros_helpers import EXECUTABLES, PACKAGES, REPO_ROOT

catkin_pkg_package = pytest.importorskip("catkin_pkg.package")

SRC = REPO_ROOT / "src"
COMMON_EXEC_DEPENDS = {"rclpy", "std_msgs", "rosgraph_msgs", "rcl_interfaces"}
ROLES = ("hydraulic_plant", "reference_gen", "ppc_controller")
#: package -> the project packages it may (and must) depend on
ALLOWED = {"axis_common": set(), **{pkg: {"axis_common"} for pkg in ROLES},
           "axis_tools": {"axis_common", *ROLES}}
assert set(ALLOWED) == set(PACKAGES)

# Top-level import name -> the package.xml (rosdep) key that provides it.
IMPORT_KEYS = {
    "rclpy": "rclpy",
    "std_msgs": "std_msgs",
    "rosgraph_msgs": "rosgraph_msgs",
    "rcl_interfaces": "rcl_interfaces",
    "builtin_interfaces": "builtin_interfaces",
    "ament_index_python": "ament_index_python",
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    **{pkg: pkg for pkg in PACKAGES},
}


def _parse(pkg: str):
    return catkin_pkg_package.parse_package(str(SRC / pkg / "package.xml"))


def _exec_depends(pkg: str) -> set[str]:
    return {d.name for d in _parse(pkg).exec_depends}


def _setup_kwargs(pkg: str, monkeypatch) -> dict:
    """Run src/<pkg>/setup.py with setuptools.setup replaced; return its keyword arguments."""
    import setuptools

    captured: dict = {}
    monkeypatch.setattr(setuptools, "setup", lambda **kw: captured.update(kw))
    monkeypatch.chdir(SRC / pkg)
    runpy.run_path(str(SRC / pkg / "setup.py"), run_name="__main__")
    return captured


def _absolute_imports(pkg: str):
    """``(file, module name)`` of every absolute import in the package's code."""
    for path in sorted((SRC / pkg / pkg).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    yield path, alias.name
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                yield path, node.module


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_parses_and_validates(pkg):
    package = _parse(pkg)
    package.validate()  # raises InvalidPackage (e.g. a maintainer e-mail catkin_pkg rejects)
    assert package.name == pkg
    assert package.package_format == 3
    assert package.get_build_type() == "ament_python"
    assert package.maintainers and all(m.email for m in package.maintainers)
    assert package.licenses


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_declares_dependencies(pkg):
    deps = _exec_depends(pkg)
    missing = (COMMON_EXEC_DEPENDS | ALLOWED[pkg] | {"python3-numpy"}) - deps
    assert not missing, f"{pkg}/package.xml lacks <exec_depend> on {sorted(missing)}"
    forbidden = (set(PACKAGES) - ALLOWED[pkg]) & deps
    assert not forbidden, f"{pkg} must not depend on {sorted(forbidden)} (a sibling or above)"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_code_imports_only_allowed_packages(pkg):
    """The import graph follows the roles: no module imports a sibling package or one above."""
    bad: dict[str, str] = {}
    for path, name in _absolute_imports(pkg):
        top = name.split(".")[0]
        if top in PACKAGES and top != pkg and top not in ALLOWED[pkg]:
            bad.setdefault(top, str(path.relative_to(REPO_ROOT)))
    assert not bad, f"{pkg} imports " + ", ".join(f"{k} (in {v})" for k, v in sorted(bad.items()))


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_covers_imports(pkg):
    """Every ROS package / rosdep-known module the code imports is an <exec_depend>."""
    deps = _exec_depends(pkg) | {pkg}
    needed: dict[str, str] = {}
    for path, name in _absolute_imports(pkg):
        key = IMPORT_KEYS.get(name.split(".")[0])
        if key and key not in deps:
            needed.setdefault(key, str(path.relative_to(REPO_ROOT)))
    assert not needed, (f"{pkg}/package.xml lacks <exec_depend> for imports: "
                        + ", ".join(f"{k} (imported in {v})" for k, v in sorted(needed.items())))


@pytest.mark.parametrize("pkg", PACKAGES)
def test_ament_resource_marker_and_setup_cfg(pkg):
    assert (SRC / pkg / "resource" / pkg).is_file()
    assert (SRC / pkg / pkg / "__init__.py").is_file()
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(SRC / pkg / "setup.cfg")
    assert cfg.get("develop", "script_dir") == f"$base/lib/{pkg}"
    assert cfg.get("install", "install_scripts") == f"$base/lib/{pkg}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_setup_py(pkg, monkeypatch):
    kw = _setup_kwargs(pkg, monkeypatch)
    assert kw["name"] == pkg
    assert kw["version"] == _parse(pkg).version, "setup.py and package.xml versions differ"
    assert pkg in kw["packages"]
    data_files = {dest: list(files) for dest, files in kw["data_files"]}
    assert f"resource/{pkg}" in data_files["share/ament_index/resource_index/packages"]
    assert "package.xml" in data_files[f"share/{pkg}"]
    scripts = set(kw["entry_points"]["console_scripts"])
    expected = {f"{exe} = {module}:main" for p, exe, module in EXECUTABLES if p == pkg}
    assert {s.replace(" ", "") for s in scripts} == {s.replace(" ", "") for s in expected}


def test_config_files_are_installed_by_axis_tools(monkeypatch):
    configs = sorted(p.name for p in (REPO_ROOT / "config").glob("*.yaml"))
    if not configs:
        pytest.skip("no config/*.yaml in the repository yet")
    kw = _setup_kwargs("axis_tools", monkeypatch)
    data_files = {dest: list(files) for dest, files in kw["data_files"]}
    installed = sorted(Path(f).name for f in data_files.get("share/axis_tools/config", []))
    assert installed == configs
