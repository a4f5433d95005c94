"""The six packages are well-formed ament_python packages whose imports follow their roles.

Roles (docs/ARCHITECTURE.md): axis_common <- hydraulic_plant, reference_gen, ppc_controller
<- axis_runtime <- axis_offline; no package imports a sibling or one above it, so the
controller needs no simulator and the runtime no study stack. package.xml parses with
catkin_pkg (colcon's parser), its dependencies match the code's imports (ast), setup.py's
install_requires match package.xml, and the executables land where ``ros2 run`` looks.
"""
from __future__ import annotations

import ast
import configparser
import re
import runpy
import sys
from pathlib import Path

import pytest

from ros_helpers import EXECUTABLES, PACKAGES, REPO_ROOT

pytestmark = pytest.mark.unit

catkin_pkg_package = pytest.importorskip("catkin_pkg.package")

SRC = REPO_ROOT / "src"
COMMON_EXEC_DEPENDS = {"rclpy", "std_msgs", "rosgraph_msgs", "rcl_interfaces"}
ROLES = ("hydraulic_plant", "reference_gen", "ppc_controller")
#: package -> the project packages it may (and must) depend on
ALLOWED = {"axis_common": set(), **{pkg: {"axis_common"} for pkg in ROLES},
           "axis_runtime": {"axis_common", *ROLES},
           "axis_offline": {"axis_common", *ROLES, "axis_runtime"}}
#: third-party modules a package must not declare or import (what a machine that only records
#: or only controls would otherwise have to install)
FORBIDDEN_THIRD_PARTY = {"axis_runtime": {"numba", "dask", "distributed", "matplotlib", "tqdm"},
                         "ppc_controller": {"dask", "distributed", "matplotlib"},
                         "hydraulic_plant": {"dask", "distributed", "matplotlib"},
                         "reference_gen": {"dask", "distributed", "matplotlib"},
                         "axis_common": {"dask", "distributed", "matplotlib"}}
assert set(ALLOWED) == set(PACKAGES)

#: Third-party top-level module -> (package.xml key, setup.py install_requires name; None for
#: a ROS package, which comes from the ROS install). The keys are rosdep keys of ros/rosdistro
#: (rosdep/python.yaml) where one exists; where none does (mcap, zstandard, lz4, foxglove-sdk,
#: pythonfmu) the pip key convention python3-<name>-pip.
THIRD_PARTY = {
    "rclpy": ("rclpy", None),
    "std_msgs": ("std_msgs", None),
    "sensor_msgs": ("sensor_msgs", None),
    "diagnostic_msgs": ("diagnostic_msgs", None),
    "rosgraph_msgs": ("rosgraph_msgs", None),
    "rcl_interfaces": ("rcl_interfaces", None),
    "lifecycle_msgs": ("lifecycle_msgs", None),
    "builtin_interfaces": ("builtin_interfaces", None),
    "ament_index_python": ("ament_index_python", None),
    "numpy": ("python3-numpy", "numpy"),
    "yaml": ("python3-yaml", "PyYAML"),
    "matplotlib": ("python3-matplotlib", "matplotlib"),
    "tqdm": ("python3-tqdm", "tqdm"),
    "websockets": ("python3-websockets", "websockets"),
    "mcap": ("python3-mcap-pip", "mcap"),
    "zstandard": ("python3-zstandard-pip", "zstandard"),
    "lz4": ("python3-lz4-pip", "lz4"),
    "foxglove": ("python3-foxglove-sdk-pip", "foxglove-sdk"),
    "rosbags": ("python3-rosbags-pip", "rosbags"),
    "numba": ("python3-numba", "numba"),
    "distributed": ("python3-distributed", "distributed"),
    "dask": ("python3-dask", "dask"),
    "scipy": ("python3-scipy", "scipy"),
    "cma": ("python3-cma-pip", "cma"),
    "pythonfmu": ("python3-pythonfmu-pip", "pythonfmu"),
}
# Top-level import name -> the package.xml (rosdep) key that provides it.
IMPORT_KEYS = {**{m: key for m, (key, _) in THIRD_PARTY.items()}, **{pkg: pkg for pkg in PACKAGES}}
#: console scripts declared before their module is written (not yet in ros_helpers.EXECUTABLES)
PLANNED_EXECUTABLES: set = set()  # entry points whose module is not written yet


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
    # each through the package's entry module (axis_common.entry.guarded)
    expected = {f"{exe} = {pkg}.entry:{exe}" for p, exe, _module in
                (*EXECUTABLES, *PLANNED_EXECUTABLES) if p == pkg}
    assert {s.replace(" ", "") for s in scripts} == {s.replace(" ", "") for s in expected}


def _third_party_imports(pkg: str) -> dict[str, str]:
    """Top-level module -> first file importing it, for every import of the package's code
    that is neither the standard library nor a package of this workspace."""
    found: dict[str, str] = {}
    for path, name in _absolute_imports(pkg):
        top = name.split(".")[0]
        if top not in sys.stdlib_module_names and top not in PACKAGES:
            found.setdefault(top, str(path.relative_to(SRC)))
    return found


def _requirement_names(kw: dict) -> set[str]:
    return {re.split(r"[\s<>=!~;\[]", r, maxsplit=1)[0].lower()
            for r in kw.get("install_requires", [])}


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_third_party_import_is_declared(pkg, monkeypatch):
    """Each third-party module the package imports (ast scan) is known to THIRD_PARTY, its key
    is an <exec_depend> of package.xml and its distribution is in setup.py's install_requires."""
    imports = _third_party_imports(pkg)
    unknown = {m: f for m, f in imports.items() if m not in THIRD_PARTY}
    assert not unknown, (f"{pkg} imports modules without a known key (add them to THIRD_PARTY "
                         f"and declare them): {unknown}")
    deps = _exec_depends(pkg)
    requires = _requirement_names(_setup_kwargs(pkg, monkeypatch))
    no_key = {THIRD_PARTY[m][0]: f for m, f in imports.items() if THIRD_PARTY[m][0] not in deps}
    assert not no_key, f"{pkg}/package.xml lacks <exec_depend> for {no_key}"
    no_req = {THIRD_PARTY[m][1]: f for m, f in imports.items()
              if THIRD_PARTY[m][1] and THIRD_PARTY[m][1].lower() not in requires}
    assert not no_req, f"{pkg}/setup.py install_requires lacks {no_req}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_and_setup_py_declare_the_same_python_distributions(pkg, monkeypatch):
    """install_requires (without setuptools) = the distributions of package.xml's Python keys."""
    by_key = {key: dist for key, dist in THIRD_PARTY.values() if dist}
    from_xml = {by_key[d].lower() for d in _exec_depends(pkg) if d in by_key}
    unmapped = {d for d in _exec_depends(pkg) if d.startswith("python3-") and d not in by_key}
    assert not unmapped, f"{pkg}/package.xml: keys not in THIRD_PARTY: {sorted(unmapped)}"
    requires = _requirement_names(_setup_kwargs(pkg, monkeypatch)) - {"setuptools"}
    assert requires == from_xml


def test_the_import_scan_sees_a_third_party_import(tmp_path, monkeypatch):
    """The scan itself: a lazy import inside a function counts, stdlib and siblings do not."""
    pkg_dir = tmp_path / "axis_common" / "axis_common"
    pkg_dir.mkdir(parents=True)
    (pkg_dir / "m.py").write_text("import os\nfrom axis_common import x\n"
                                  "def f():\n    import zstandard.backend\n")
    monkeypatch.setitem(globals(), "SRC", tmp_path)
    assert _third_party_imports("axis_common") == {"zstandard": "axis_common/axis_common/m.py"}


def _guarded_targets(path: Path) -> dict[str, str]:
    """``name = guarded("module:function")`` assignments of an entry module: name -> target."""
    found = {}
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) \
                and getattr(node.value.func, "id", None) == "guarded":
            found[node.targets[0].id] = node.value.args[0].value
    return found


def test_console_scripts_name_existing_modules_with_main(monkeypatch):
    """Every console script is its package's entry module's guard of the module EXECUTABLES
    names, and that module exists and defines main (planned ones once written)."""
    modules = {(p, exe): module for p, exe, module in EXECUTABLES}
    for pkg in PACKAGES:
        scripts = _setup_kwargs(pkg, monkeypatch)["entry_points"]["console_scripts"]
        targets = _guarded_targets(SRC / pkg / pkg / "entry.py") if scripts else {}
        for script in scripts:
            exe, target = (x.strip() for x in script.split("="))
            assert target == f"{pkg}.entry:{exe}", script
            module, func = targets[exe].split(":")
            assert (func, modules.get((pkg, exe))) == ("main", module), (script, targets[exe])
            path = SRC / pkg / (module.replace(".", "/") + ".py")
            if not path.is_file():
                assert (pkg, exe, module) in PLANNED_EXECUTABLES, f"{script}: no {path}"
                continue
            tree = ast.parse(path.read_text(encoding="utf-8"))
            assert any(isinstance(n, ast.FunctionDef) and n.name == func for n in tree.body), (
                f"{script}: {path} defines no {func}()")


def test_config_files_are_installed_by_axis_runtime(monkeypatch):
    configs = sorted(p.name for ext in ("*.yaml", "*.json", "*.xml", "*.urdf")
                     for p in (REPO_ROOT / "config").glob(ext))  # presets, layouts, the URDF
    assert {"foxglove_layout.json", "default.yaml", "axis.urdf"} <= set(configs)
    kw = _setup_kwargs("axis_runtime", monkeypatch)
    data_files = {dest: list(files) for dest, files in kw["data_files"]}
    installed = sorted(Path(f).name for f in data_files.get("share/axis_runtime/config", []))
    assert installed == configs


@pytest.mark.parametrize("pkg", sorted(FORBIDDEN_THIRD_PARTY))
def test_no_forbidden_third_party_dependency(pkg):
    """The runtime declares and imports neither numba, Dask nor matplotlib; no node package
    declares or imports the study stack."""
    forbidden = FORBIDDEN_THIRD_PARTY[pkg]
    imported = {m: f for m, f in _third_party_imports(pkg).items() if m in forbidden}
    assert not imported, f"{pkg} imports {imported}"
    keys = {THIRD_PARTY[m][0] for m in forbidden}
    declared = keys & _exec_depends(pkg)
    assert not declared, f"{pkg}/package.xml declares {sorted(declared)}"


def test_controller_does_not_depend_on_the_plant():
    """An axis installs the controller without the simulator (the predictor's model is the
    shared axis_common.physics)."""
    assert "hydraulic_plant" not in _exec_depends("ppc_controller")
    users = sorted({str(p.relative_to(SRC)) for p, name in _absolute_imports("ppc_controller")
                    if name.split(".")[0] == "hydraulic_plant"})
    assert not users, f"ppc_controller imports hydraulic_plant in {users}"


@pytest.mark.graph
def test_recording_tools_load_without_numba_dask_or_matplotlib():
    """Importing the recorder, bag I/O, playback, live bridge and parameter CLI loads none of
    the offline stack (numba is imported only when a kernel first runs)."""
    import subprocess

    code = ("import sys\n"
            "import axis_runtime.recorder_node, axis_runtime.bag, axis_runtime.playback, "
            "axis_runtime.live_bridge, axis_runtime.param_cli, axis_runtime.mcap_reader\n"
            "print(' '.join(sorted(m for m in ('numba', 'dask', 'distributed', 'matplotlib') "
            "if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "", f"loaded: {out.stdout.strip()}"
