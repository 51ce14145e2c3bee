"""The packages' declared dependencies equal their imports, and the layers depend one way.

Every package under src/ is an ament_python package (package.xml format 3, setup.py, resource
marker); what it imports (outside its test/ folder) is exactly what setup.py's install_requires
and package.xml's exec_depend declare, and it imports only packages of lower layers.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
#: bottom layer first; a package may import only packages listed before it
LAYERS = [
    "maglev_params",
    "maglev_interfaces",
    "maglev_guideway",
    "maglev_vehicle",
    "maglev_control",
    "maglev_cosim",
    "maglev_runtime",
    "maglev_nodes",
    "maglev_app",
]
CORES = ("maglev_guideway", "maglev_vehicle", "maglev_control")
#: the layers above the physics cores (co-simulation and up)
ABOVE_CORES = LAYERS[LAYERS.index("maglev_cosim") :]
#: import name -> distribution name (setup.py) for the third-party packages the project uses
DIST = {
    "numpy": "numpy",
    "scipy": "scipy",
    "numba": "numba",
    "yaml": "PyYAML",
    "osqp": "osqp",
    "zenoh": "eclipse-zenoh",
    "rosbags": "rosbags",
    "mcap": "mcap",
    "matplotlib": "matplotlib",
    "xxhash": "xxhash",
    "foxglove": "foxglove-sdk",
    "setproctitle": "setproctitle",
}
#: optional imports: only where the named package is installed (guarded, never declared)
OPTIONAL = {"rclpy", "rosidl_runtime_py"}
#: rosdep keys of the distributions that have one (the others come from PyPI, see package.xml)
ROSDEP = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "numba": "python3-numba",
    "PyYAML": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "setproctitle": "python3-setproctitle",
}


def _imports(pkg: str) -> set[str]:
    """Top-level modules imported by the package's code (not its tests)."""
    out = set()
    for f in (SRC / pkg / pkg).rglob("*.py"):
        for n in ast.walk(ast.parse(f.read_text())):
            if isinstance(n, ast.Import):
                out.update(a.name.split(".")[0] for a in n.names)
            elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                out.add(n.module.split(".")[0])
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    return {m for m in out if m not in stdlib and m != pkg and m not in OPTIONAL}


def _install_requires(pkg: str) -> set[str]:
    text = (SRC / pkg / "setup.py").read_text()
    block = re.search(r"install_requires=\[(.*?)\]", text, re.S).group(1)
    return {re.split(r"[<>=!~ ]", r)[0] for r in re.findall(r'"([^"]+)"', block)}


def _exec_depends(pkg: str) -> set[str]:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    assert root.get("format") == "3" and root.findtext("name") == pkg
    return {e.text for e in root.iter("exec_depend")}


@pytest.mark.parametrize("pkg", LAYERS)
def test_declared_dependencies_equal_the_imports(pkg):
    imports = _imports(pkg)
    unknown = {m for m in imports if m not in DIST and m not in LAYERS}
    assert not unknown, f"{pkg} imports {unknown}: add them to DIST (and to setup.py)"
    expected = {DIST.get(m, m) for m in imports}
    assert _install_requires(pkg) == expected
    ros = {ROSDEP[d] for d in expected if d in ROSDEP} | {d for d in expected if d in LAYERS}
    assert _exec_depends(pkg) == ros
    assert (SRC / pkg / "resource" / pkg).is_file() and (SRC / pkg / "setup.cfg").is_file()


@pytest.mark.parametrize("pkg", LAYERS)
def test_a_layer_imports_only_layers_below_it(pkg):
    ours = _imports(pkg) & set(LAYERS)
    above = {m for m in ours if LAYERS.index(m) >= LAYERS.index(pkg)}
    assert not above, f"{pkg} imports {above}, which are not below it"


@pytest.mark.parametrize("pkg", CORES)
def test_cores_need_no_middleware_or_plotting(pkg):
    deps = _install_requires(pkg)
    assert not deps & {"eclipse-zenoh", "rosbags", "mcap", "matplotlib", *ABOVE_CORES}, deps


def test_every_package_carries_its_unit_tests():
    for pkg in LAYERS:
        tests = list((SRC / pkg / "test").glob("test_*.py"))
        assert tests, f"{pkg} has no test/ with unit tests (colcon test runs them)"


@pytest.mark.parametrize("pkg", CORES)
def test_cores_import_with_middleware_and_plotting_blocked(pkg):
    """Every module of a core imports in an interpreter where zenoh, rosbags, mcap, matplotlib
    and the packages above the cores cannot be imported.
    """
    blocked = ["zenoh", "rosbags", "mcap", "matplotlib", *ABOVE_CORES]
    mods = sorted(
        ".".join(f.relative_to(SRC / pkg).with_suffix("").parts)
        for f in (SRC / pkg / pkg).rglob("*.py")
    )
    code = (
        f"import sys, importlib\nfor m in {blocked!r}: sys.modules[m] = None\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]


def _njit_decorators(path: Path):
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.FunctionDef):
            for d in node.decorator_list:
                f = d.func if isinstance(d, ast.Call) else d
                if getattr(f, "id", getattr(f, "attr", None)) in ("njit", "jit"):
                    yield node.name, d


def test_every_compiled_kernel_is_cached_and_uses_numpy_division_semantics():
    """Every numba kernel is compiled with ``cache=True`` (loaded, not compiled, at start-up)
    and ``error_model="numpy"``: a division by zero gives inf/nan, which the run policy reports
    as divergence, instead of a ZeroDivisionError, and numba leaves out the zero check before
    every division (measured: the vehicle's RK4 step 25 -> 18 us, the same bits).  (Integer
    division by zero gives 0 then: no kernel divides by a variable integer.)
    """
    found, wrong = 0, []
    for path in sorted(SRC.glob("*/*/**/*.py")):
        if "test" in path.parts:
            continue
        for name, d in _njit_decorators(path):
            found += 1
            kw = {k.arg: getattr(k.value, "value", None) for k in getattr(d, "keywords", [])}
            if kw.get("cache") is not True or kw.get("error_model") != "numpy":
                wrong.append(f"{path.relative_to(SRC)}:{name} {kw}")
    assert found >= 30 and not wrong, wrong
