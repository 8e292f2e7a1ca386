"""The core never imports Qt or click: stages stay plain functions that the CLI and GUI adapt."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "navgis"
CORE = ["capture", "process", "geometry", "export", "model", "formats", "sim"]
CORE_FILES = ["config.py", "pipeline.py", "evaluate.py", "errors.py", "__init__.py"]
FORBIDDEN = ("PySide6", "PyQt5", "PyQt6", "pyqtgraph", "click", "tqdm", "navgis.gui", "navgis.cli")


def _core_files():
    for name in CORE:
        yield from sorted((PACKAGE / name).rglob("*.py"))
    for name in CORE_FILES:
        yield PACKAGE / name


def _imports(path: Path):
    tree = ast.parse(path.read_text(), str(path))
    pkg = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.rsplit(".", node.level - 1)[0] if node.level > 1 else pkg
                yield f"{base}.{node.module}" if node.module else base
            else:
                yield node.module or ""


@pytest.mark.parametrize("path", list(_core_files()), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_core_module_imports_no_ui(path):
    bad = [m for m in _imports(path) if m.split(".")[0] in FORBIDDEN or m.startswith(FORBIDDEN)]
    assert not bad, f"{path.relative_to(PACKAGE)} imports {bad}"


def test_running_the_pipeline_loads_no_ui_module():
    code = ("import sys, navgis.pipeline, navgis.formats.survey_mcap, navgis.sim.simulate, navgis.export.kml, "
            "navgis.export.gpkg, navgis.evaluate; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('PySide6','click','pyqtgraph','tqdm')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_declared_dependencies_are_the_ones_the_package_imports():
    """A dependency nobody imports is dead weight on every install; an import nobody declares
    works only while another package happens to pull it in (affine came with rasterio)."""
    import tomllib
    from importlib.metadata import packages_distributions

    from packaging.requirements import Requirement

    def norm(name: str) -> str:
        return name.lower().replace("_", "-")

    project = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())["project"]
    reqs = [Requirement(d) for d in project["dependencies"]]
    declared = {norm(r.name) for r in reqs if r.marker is None or r.marker.evaluate()}   # this platform's
    owner = {mod: {norm(d) for d in dists} for mod, dists in packages_distributions().items()}
    imported = {name.split(".")[0] for path in PACKAGE.rglob("*.py") for name in _imports(path)}
    imported = {top for top in imported if top and top != "navgis" and top not in sys.stdlib_module_names}
    assert sorted(imported - set(owner)) == []          # every import is an installed package
    used = set().union(*(owner[top] for top in imported))
    assert sorted(used - declared) == []                # and declared
    assert sorted(declared - used) == []                # and nothing declared goes unused
