"""The import graph of `frontend` and `backend`, read statically from the source (ast):
no import circle, no import against the layer order below, and function-local imports
only where `LOCAL_IMPORTS` says why.

Every import statement is an edge: module level, `if TYPE_CHECKING:` blocks, `try:`
blocks and function bodies alike (`from . import x` is an edge to the module `x`
when `x` is one). An edge goes to the deepest module of the two packages the
statement names; imports of other packages (numpy, gtsam, the standard library) are
no edges but are listed among the function-local imports.
"""

from __future__ import annotations

import ast
import fnmatch
import importlib
import inspect
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("frontend", "backend")

LAYERS: tuple[tuple[str, int], ...] = (
    ("frontend", 0),  # sensors -> measurements (OpenCV, numpy): never the backend
    ("backend.vio", 1),  # the estimator (GTSAM); owns PipelineConfig
    ("backend.evaluation", 2),  # metrics, run folder I/O, reports, consistency
    ("backend.baselines", 3),  # COLMAP baseline and the VIO-vs-COLMAP comparison
    ("backend.config", 4),  # loading PipelineConfig from YAML and --set
    ("backend.resources", 4),  # shipped presets and device files
    ("backend.stages", 5),  # the stage layer the CLI, experiments and API share
    ("backend.viewer", 5),  # rerun viewer of a run folder
    ("backend.experiments", 6),  # experiment files, executors, tables
    ("backend.commands", 7),  # one module per subcommand
    ("backend.cli", 8),  # `mobivio`
    ("backend", 9),  # backend/__init__.py: the public API, re-exported lazily
)
"""A module's layer is its longest matching prefix; a module may import only from
its own layer or a lower one (within a layer, the circle test keeps order)."""


@dataclass(frozen=True)
class Local:
    """One function-local import."""

    module: str  # the importing module
    imported: str  # the module of the two packages it names, else its top name
    line: int


LOCAL_IMPORTS: dict[tuple[str, str], str] = {
    # (importing module, imported module; fnmatch patterns) -> why it is imported late
    ("backend.commands.*", "backend.*"): (
        "a command imports its stages when it runs: `mobivio --help` imports every"
        " command module and stays light"
    ),
    ("backend.commands.*", "frontend.*"): "as above",
    ("backend.commands.imu", "numpy"): "as above",
    ("backend.cli", "*"): (
        "the frontend's fork server starts before any command module is imported"
        " (tests/test_cli.py)"
    ),
    ("backend.stages", "backend.baselines.compare"): (
        "matplotlib and open3d: the compare stage only"
    ),
    ("backend.stages", "backend.evaluation.*"): (
        "evo and scipy (metrics, consistency): not for simulate, sfm or track"
    ),
    ("backend.stages", "frontend.sim*"): "the simulator's scipy: its stage only",
    ("backend.stages", "frontend.imu_noise.*"): (
        "scipy and matplotlib of the static-log analysis: its stage only"
    ),
    ("backend.experiments.runner", "ray"): "Ray, the `ray` executor only (extra)",
    ("backend.experiments.runner", "backend.experiments.plots"): "matplotlib",
    ("backend.evaluation.run_io", "backend.evaluation.report"): (
        "matplotlib only when the report is written"
    ),
    ("backend.viewer", "rerun"): "rerun-sdk, the `view` extra",
    ("backend.baselines.sfm", "pycolmap"): "pycolmap (~1 s): SfM only",
    ("backend.baselines.colmap_export", "pycolmap"): "pycolmap (~1 s): export only",
    ("backend.baselines.compare_common", "open3d"): "open3d (~1 s): point clouds",
    ("backend.evaluation.exports", "open3d"): "open3d (~1 s): PLY export only",
    ("backend.evaluation.trajectory_io", "evo"): "evo's file readers: eval only",
    ("backend.evaluation.consistency_report", "matplotlib"): "its figures only",
    ("backend.evaluation.calibration_report", "matplotlib"): "its figures only",
    ("backend.baselines.gyro_check", "matplotlib"): "its figure only",
    ("frontend.geometry", "scipy"): (
        "scipy.spatial costs ~0.4 s of each frontend child's start (`_rotation`)"
    ),
    ("frontend.geometry", "cv2"): "geometry stays numpy-only at import",
    ("frontend.tracking.refine", "scipy"): "scipy.spatial, as in frontend.geometry",
    ("frontend.types", "cv2"): "the data contracts stay numpy-only at import",
    ("frontend.datasets.*", "cv2"): (
        "readers, writers and importers are imported by light commands (info,"
        " import, export): cv2 only where images are read or written"
    ),
    ("frontend.datasets.video_imu", "frontend.camera"): (
        "the lens models import cv2: only when a video's frames are read"
    ),
    ("frontend.datasets.rosbag", "rosbags"): "rosbags: bags only",
    ("frontend.datasets.bag_write", "rosbags"): "rosbags: bags only",
    ("frontend.datasets.rosbag", "apsw"): "the SQLite of ROS 2 bags: bags only",
    ("frontend.datasets.video_imu", "telemetry_parser"): "the `video` extra",
    ("frontend.sim.scene", "open3d"): "open3d (~1 s): the renderer only",
    ("frontend.process", "multiprocessing"): (
        "the fork server's private modules, only when it is started"
    ),
}


def modules() -> dict[str, Path]:
    """Dotted name -> file of every module of `PACKAGES`."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def _targets(
    mods: dict[str, Path], module: str, is_package: bool, node: ast.AST
) -> list[str]:
    """The modules an import statement names: of the packages, the deepest that
    exists; otherwise the top-level name (`cv2`, `scipy`)."""
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        assert isinstance(node, ast.ImportFrom)
        if node.level:
            base = module.split(".")[: None if is_package else -1]
            base = base[: len(base) - node.level + 1]
            prefix = ".".join(base + ([node.module] if node.module else []))
        else:
            prefix = node.module or ""
        names = [
            f"{prefix}.{a.name}" if f"{prefix}.{a.name}" in mods else prefix
            for a in node.names
        ]
    out = []
    for name in names:
        if name.split(".")[0] not in PACKAGES:
            out.append(name.split(".")[0])
            continue
        while name not in mods:
            name = name.rpartition(".")[0]
        out.append(name)
    return out


def import_graph() -> tuple[dict[str, set[str]], list[Local]]:
    """Edges between the packages' modules (every import statement), and the
    function-local imports."""
    mods = modules()
    edges: dict[str, set[str]] = defaultdict(set)
    local: list[Local] = []
    for module, path in mods.items():
        is_package = path.name == "__init__.py"

        def visit(node: ast.AST, in_function: bool, module=module, pkg=is_package):
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.Import | ast.ImportFrom):
                    for target in _targets(mods, module, pkg, child):
                        if target in mods and target != module:
                            edges[module].add(target)
                        if in_function:
                            local.append(Local(module, target, child.lineno))
                inner = isinstance(
                    child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda
                )
                visit(child, in_function or inner)

        visit(ast.parse(path.read_text(), str(path)), False)
    return edges, local


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One import circle (a list of modules, the first repeated last), or None."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def dfs(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for t in sorted(edges.get(m, ())):
            if state.get(t) == 1:
                return path[path.index(t) :] + [t]
            if t not in state and (found := dfs(t)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state and (found := dfs(m)):
            return found
    return None


def layer(module: str) -> tuple[str, int]:
    best = max(
        (p for p in LAYERS if module == p[0] or module.startswith(p[0] + ".")),
        key=lambda p: len(p[0]),
    )
    return best


def test_no_import_circle_and_no_upward_import():
    """Any circle among the modules (hidden in a function or under TYPE_CHECKING
    too) fails, printed; so does an import of a higher layer (`LAYERS`)."""
    edges, _ = import_graph()
    assert sum(len(t) for t in edges.values()) > 300  # the graph was read
    cycle = find_cycle(edges)
    assert cycle is None, "import circle: " + " -> ".join(cycle or ())
    upward = sorted(
        f"{m} ({layer(m)[0]}) imports {t} ({layer(t)[0]})"
        for m, targets in edges.items()
        for t in targets
        if layer(t)[1] > layer(m)[1]
    )
    assert not upward, "imports against the layer order:\n" + "\n".join(upward)


def test_function_local_imports_are_listed_with_a_reason():
    """A function-local import hides an edge of the graph: only those in
    `LOCAL_IMPORTS` (heavy or optional dependencies, the CLI's start) are allowed,
    and every entry there is still used."""
    _, local = import_graph()
    assert local  # the commands' imports at least

    def entry(imp: Local) -> tuple[str, str] | None:
        return next(
            (
                key
                for key in LOCAL_IMPORTS
                if fnmatch.fnmatchcase(imp.module, key[0])
                and fnmatch.fnmatchcase(imp.imported, key[1])
            ),
            None,
        )

    unlisted = sorted(
        f"{imp.module}:{imp.line} imports {imp.imported}"
        for imp in local
        if entry(imp) is None
    )
    assert not unlisted, (
        "function-local imports not in LOCAL_IMPORTS (import at module level, or"
        " list them with the reason):\n" + "\n".join(unlisted)
    )
    used = {entry(imp) for imp in local}
    assert set(LOCAL_IMPORTS) <= used, set(LOCAL_IMPORTS) - used


def test_the_graph_reader_sees_hidden_imports(tmp_path, monkeypatch):
    """The reader itself: a circle through a function body and a TYPE_CHECKING
    block, and `from . import x`, are edges (a reader that missed them would pass
    everything)."""
    pkg = tmp_path / "frontend"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from .b import g\n")
    (pkg / "b.py").write_text(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from . import c\n"
    )
    (pkg / "c.py").write_text("from frontend import a\n")
    (tmp_path / "backend").mkdir()
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    edges, local = import_graph()
    assert edges["frontend.a"] == {"frontend.b"}
    assert edges["frontend.b"] == {"frontend.c"}
    assert edges["frontend.c"] == {"frontend.a"}
    assert find_cycle(edges) == ["frontend.a", "frontend.b", "frontend.c", "frontend.a"]
    assert local == [Local("frontend.a", "frontend.b", 2)]


MOVED = (
    # (old module, name, new module): moved by issue 39, still importable from old
    ("frontend.tracking.tracker", "FrameResult", "frontend.contracts"),
    ("frontend.tracking.tracker", "FrontendStats", "frontend.contracts"),
    ("frontend.tracking.stereo", "StereoRig", "frontend.geometry"),
    ("frontend.tracking.stereo", "triangulate", "frontend.geometry"),
    ("backend.vio.initialization", "gravity_aligned_rotation", "frontend.geometry"),
    ("backend.vio.alignment", "AlignmentConfig", "backend.vio.alignment_types"),
    ("backend.vio.alignment", "AlignmentResult", "backend.vio.alignment_types"),
    ("backend.vio.alignment", "VisualStructure", "backend.vio.alignment_types"),
    ("backend.vio.structure", "VisualStructure", "backend.vio.alignment_types"),
    ("backend.vio.structure", "Obs", "backend.vio.observations"),
    (
        "backend.baselines.compare",
        "camera_trajectory",
        "backend.baselines.compare_common",
    ),
    ("backend.config", "PipelineConfig", "backend.vio.config"),
    ("backend.stages", "Comparison", "backend.baselines.compare"),
)


def test_moved_names_keep_their_old_import_path():
    """A name moved into the contracts layer is the same object from its old
    module (users' imports keep working)."""
    for old, name, new in MOVED:
        moved = getattr(importlib.import_module(new), name)
        assert getattr(importlib.import_module(old), name) is moved, (old, name)
        if inspect.isclass(moved) or inspect.isfunction(moved):  # defined there
            assert moved.__module__ == new, (new, name)


if __name__ == "__main__":  # python tests/test_imports.py [ROOT]: the graph's numbers
    if len(sys.argv) > 1:
        ROOT = Path(sys.argv[1]).resolve()
    graph, local_imports = import_graph()
    statements = {(imp.module, imp.line) for imp in local_imports}
    print(f"modules: {len(modules())}")
    print(f"edges: {sum(len(t) for t in graph.values())}")
    print(f"function-local import statements: {len(statements)}")
    print(f"first import circle: {find_cycle(graph)}")
