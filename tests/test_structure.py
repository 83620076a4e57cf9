"""The shape of the code: no import cycle inside a package, scripts that only wire artifacts,
label rendering without the heavy libraries, an installed package that works outside the
checkout."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import zipfile

import pytest

from tests.conftest import REPO

SRC = REPO / "src"


def _module_imports() -> dict[str, set[str]]:
    """xdmap module -> the xdmap modules it imports, at module level or inside a function (a
    deferred import still needs its module: a circle through one is a circle), outside
    TYPE_CHECKING blocks. ``from pkg import sub`` of a submodule needs the submodule; of a name,
    the module that defines it. Third-party imports are not followed."""
    paths = {".".join(p.relative_to(SRC).with_suffix("").parts).removesuffix(".__init__"): p
             for p in (SRC / "xdmap").rglob("*.py")}
    graph = {}
    for name, path in paths.items():
        tree = ast.parse(path.read_text())
        typing_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If)
                       and "TYPE_CHECKING" in ast.unparse(node.test) for n in ast.walk(node)}
        found = set()
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.ImportFrom):
                assert not node.level, f"{name}: relative import"
                subs = [f"{node.module}.{a.name}" for a in node.names]
                targets = [s for s in subs if s in paths] + ([node.module] if not all(s in paths for s in subs) else [])
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            found |= {t for t in targets if t in paths and t != name}
        graph[name] = found
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                return stack[stack.index(d):] + [d]
            if d not in state and (found := visit(d)):
                return found
        state[m] = 2
        stack.pop()
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_no_import_cycle_anywhere_in_the_package():
    graph = _module_imports()
    assert "xdmap.detect.base" in graph and "xdmap.artifacts" in graph["xdmap.detect.base"]
    assert _cycle(graph) is None, " -> ".join(_cycle(graph))


def test_the_import_graph_reads_imports_inside_functions():
    graph = _module_imports()
    assert "xdmap.learn.jobs" in graph["xdmap.studies.learning_curves"]  # imported inside train_point


# Every package (or top-level module) of xdmap on a floor; an import may go down or sideways,
# never up. Floors: the base (no xdmap import beyond it), the data (raw drives, result
# artifacts), the results layout the DAG targets, the stages in pipeline order, the models,
# what sits on all of them.
LAYERS = {
    "xdmap": 0, "io": 0, "labels": 0, "logs": 0, "seeding": 0, "parallel": 0, "tables": 0, "variants": 0,
    "geometry": 0,
    "formats": 1, "metrics": 1, "motion": 1, "plotting": 1, "artifacts": 1,
    "drive": 2, "config": 2,
    "workflow": 3,
    "sim": 4, "detect": 5, "poses": 5, "split": 5, "mapping": 6, "render": 7, "figures": 7,
    "learn": 8, "studies": 9, "browser": 9, "resources": 10, "progress": 10,
}
UPWARD: set[tuple[str, str]] = set()
"""The imports that go up a floor: none today (the last, artifacts -> sim.city, went when the
city's codec moved onto City). A new upward import fails the test; an exception listed here
may only shrink."""


def _floor(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def test_every_import_goes_down_or_sideways_on_the_layer_map():
    graph = _module_imports()
    unplaced = sorted({_floor(m) for m in graph} - set(LAYERS))
    assert not unplaced, f"place these in LAYERS: {unplaced}"
    upward = {(a, b) for a, deps in graph.items() for b in deps if LAYERS[_floor(b)] > LAYERS[_floor(a)]}
    assert upward - UPWARD == set(), f"imports that go up a floor: {sorted(upward - UPWARD)}"
    assert UPWARD - upward == set(), f"gone, so remove from UPWARD: {sorted(UPWARD - upward)}"


MAX_MODULE_LINES = 600
LONG_MODULES: dict[str, str] = {}
"""Modules allowed past MAX_MODULE_LINES, each with its reason (issue 27: none today)."""


def test_no_module_is_longer_than_600_lines():
    """A module past 600 lines holds several concepts; split it along them, or list it in
    LONG_MODULES with the reason it is one."""
    long = {str(p.relative_to(SRC)): n for p in sorted(SRC.rglob("*.py"))
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES and str(p.relative_to(SRC)) not in LONG_MODULES}
    assert long == {}, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_the_cycle_finder_finds_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


RESULT_READERS = re.compile(r"np\.load\(|pd\.read_parquet|pq\.read_table|read_csv|json\.load|yaml\.safe_load|(?<![.\w])open\(")


@pytest.mark.parametrize("script", sorted((REPO / "workflow" / "scripts").glob("*.py")), ids=lambda p: p.name)
def test_scripts_read_and_write_results_only_through_the_artifacts(script):
    text = script.read_text()
    assert not RESULT_READERS.search(text), f"{script.name} opens a file by hand"
    assert "zip(" not in text, f"{script.name} pairs inputs by position"
    code = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith(("#", '"""'))]
    assert len(code) <= 20, f"{script.name}: {len(code)} lines; logic belongs in src/xdmap"
    assert not re.search(r"^\s*(for|while|if|def|class)\b", text, re.M), f"{script.name} holds logic"


def test_label_rendering_and_the_artifacts_import_neither_open3d_nor_gtsam_nor_torch():
    code = ("import sys; import xdmap.artifacts, xdmap.render.sequence, xdmap.render.quality, "
            "xdmap.render.label_figures, xdmap.render.export, xdmap.split; "
            "print(sorted(m for m in ('open3d', 'gtsam', 'torch') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def _loaded_xdmap_modules(*modules: str) -> list[str]:
    code = f"import sys; import {', '.join(modules)}; print(sorted(m for m in sys.modules if m.startswith('xdmap')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return ast.literal_eval(out.strip())


def test_the_artifacts_package_is_a_leaf():
    """It imports only io, labels and geometry.primitives: the machinery and the schemas, no
    container with behaviour (issue 27)."""
    assert _loaded_xdmap_modules("xdmap.artifacts") == [
        "xdmap", "xdmap.artifacts", "xdmap.artifacts.core", "xdmap.artifacts.frames", "xdmap.artifacts.schemas",
        "xdmap.geometry", "xdmap.geometry.primitives", "xdmap.io", "xdmap.labels"]


@pytest.mark.parametrize("module", ["xdmap.detect.base", "xdmap.detect.factory", "xdmap.render.range_image",
                                    "xdmap.split", "xdmap.poses.table", "xdmap.render.labelset"])
def test_the_detector_the_range_image_and_the_split_load_neither_the_simulator_nor_the_metrics(module):
    loaded = _loaded_xdmap_modules(module)
    assert module in loaded
    assert [m for m in loaded if m.startswith(("xdmap.sim", "xdmap.metrics"))] == []


def test_the_kitti360_layout_the_dag_reads_is_pure_paths():
    """The Snakefile's helpers read a download's layout (xdmap.workflow, xdmap.resources): that
    loads neither the importer's parsers nor the drive's reader, validator and writer."""
    loaded = _loaded_xdmap_modules("xdmap.drive.kitti360.layout")
    assert [m for m in loaded if m.startswith("xdmap.drive")] == [
        "xdmap.drive", "xdmap.drive.format", "xdmap.drive.kitti360", "xdmap.drive.kitti360.layout"]


def test_the_installed_package_validates_configs_outside_the_checkout(tmp_path):
    """Build the wheel, install it into a folder of its own and load a config from elsewhere:
    the schema comes with the package."""
    wheel_dir = tmp_path / "wheel"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--quiet",
                    "-w", str(wheel_dir), str(REPO)], check=True, capture_output=True, text=True, timeout=300)
    wheel = next(wheel_dir.glob("xdmap-*.whl"))
    assert "xdmap/schemas/config.schema.yaml" in zipfile.ZipFile(wheel).namelist()
    target = tmp_path / "site"
    with zipfile.ZipFile(wheel) as zf:
        zf.extractall(target)  # a wheel is a zip of the installed files
    config = tmp_path / "mine.yaml"
    config.write_text((REPO / "config" / "ci.yaml").read_text())
    code = ("import xdmap, xdmap.config; assert xdmap.__file__.startswith(%r), xdmap.__file__; "
            "print(xdmap.config.load_config('mine.yaml')['mapping']['facing']['min_points'])" % str(target))
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "5"


def _per_sequence_reads(tree: ast.AST) -> list[ast.Call]:
    """The calls of a script that read one per-sequence result file: ``artifacts.X.load(path)`` of
    an artifact keyed by sequence, ``load_poses/load_labels/load_inputs(path)``; not
    those inside a comprehension (an aggregation over every sequence, each file keyed by what it
    records)."""
    from xdmap import artifacts

    inside = {id(n) for comp in ast.walk(tree) if isinstance(comp, (ast.ListComp, ast.DictComp, ast.GeneratorExp))
              for n in ast.walk(comp)}
    calls = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call) or id(node) in inside:
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id in ("load_poses", "load_labels", "load_inputs"):
            calls.append(node)
        elif not isinstance(f, ast.Attribute):
            continue
        elif (f.attr == "load" and isinstance(f.value, ast.Attribute) and ast.unparse(f.value.value) == "artifacts"
              and "sequence" in getattr(getattr(artifacts, f.value.attr, None), "keys", ())):
            calls.append(node)
    return calls


def test_every_per_sequence_read_names_the_sequence_it_expects():
    """A map, poses, detections, split or labels file of another sequence copied into place must be
    refused, not used: every script that reads one such file passes the sequence it expects
    (the file records its own; the reader compares them)."""
    missing, checked = [], 0
    for path in sorted((REPO / "workflow" / "scripts").glob("*.py")):
        for call in _per_sequence_reads(ast.parse(path.read_text())):
            checked += 1
            if "sequence" not in {k.arg for k in call.keywords}:
                missing.append(f"{path.name}:{call.lineno}: {ast.unparse(call)[:90]}")
    assert checked >= 30 and not missing, missing
