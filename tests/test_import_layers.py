"""matc's modules import one another without a cycle, and the layers'
contracts see every import.

grimp (the graph import-linter's contracts are checked on, pyproject.toml
[tool.importlinter]) reads every import statement, the function-local ones
kept for start-up time too, so a cycle or an upward import cannot hide in a
function.  The contracts themselves run in .ci/test (lint-imports); here: no
module is part of a cycle (a package's __init__ counts as a module), and the
two things the contracts rely on, checked on a small package of their own."""
from __future__ import annotations

import textwrap

import grimp


def import_cycles(graph) -> list[list[str]]:
    """Every set of modules that import each other round a circle (the
    strongly connected components of more than one module, by matc's own
    graph library), each sorted, in order."""
    from matc.ir.graph import strongly_connected
    succ = {m: sorted(graph.find_modules_directly_imported_by(m)) for m in sorted(graph.modules)}
    return sorted(sorted(c) for c in strongly_connected(succ) if len(c) > 1)


def _shown(graph, cycles) -> str:
    """Each cycle's imports, with the lines that make them (what to break)."""
    lines = []
    for cycle in cycles:
        members = set(cycle)
        lines.append(f"{len(cycle)} modules: {', '.join(cycle)}")
        for module in cycle:
            for other in sorted(graph.find_modules_directly_imported_by(module) & members):
                for d in graph.get_import_details(importer=module, imported=other):
                    lines.append(f"  {module} -> {other} (l.{d['line_number']}: {d['line_contents']})")
    return "\n".join(lines)


#: Imports that close a cycle in files another change rewrites, left out of the
#: graph until it lands (importer, imported): each entry must still be an
#: import, so the list only shrinks.  The run layer's one orchestrator (issue
#: 21) removes this one: the preview reads the source's bitmaps through the
#: bake's run module, which imports the preview.
KNOWN_CYCLE_IMPORTS: list = [      # (importer, imported) of a cycle being taken apart; none now
]


def test_matc_has_no_import_cycles():
    graph = grimp.build_graph("matc", cache_dir=None)
    assert len(graph.modules) > 100         # the whole package was read
    for importer, imported in KNOWN_CYCLE_IMPORTS:
        assert graph.direct_import_exists(importer=importer, imported=imported), \
            f"{importer} no longer imports {imported}: delete it from KNOWN_CYCLE_IMPORTS"
        graph.remove_import(importer=importer, imported=imported)
    cycles = import_cycles(graph)
    assert cycles == [], "import cycles among matc's modules:\n" + _shown(graph, cycles)


def _package(tmp_path, monkeypatch, files: dict) -> grimp.ImportGraph:
    pkg = tmp_path / "layered_probe"
    pkg.mkdir()
    for name, text in {"__init__.py": "", **files}.items():
        (pkg / name).write_text(textwrap.dedent(text))
    monkeypatch.syspath_prepend(str(tmp_path))
    return grimp.build_graph("layered_probe", cache_dir=None)


def test_a_cycle_through_a_function_local_import_is_found(tmp_path, monkeypatch):
    graph = _package(tmp_path, monkeypatch, {
        "high.py": "from layered_probe import low\n",
        "low.py": "def later():\n    from layered_probe import high\n    return high\n",
        "alone.py": "import os\n",
    })
    assert import_cycles(graph) == [["layered_probe.high", "layered_probe.low"]]


def test_a_layer_importing_upwards_inside_a_function_breaks_the_layers(tmp_path, monkeypatch):
    """What import-linter's layers contract asks grimp, on an upward import
    kept inside a function (as matc keeps its lazy ones)."""
    graph = _package(tmp_path, monkeypatch, {
        "high.py": "from layered_probe import low\n",
        "low.py": "def later():\n    from layered_probe.high import x\n    return x\n",
    })
    broken = graph.find_illegal_dependencies_for_layers(layers=("high", "low"), containers={"layered_probe"})
    assert [(d.importer, d.imported) for d in broken] == [("layered_probe.low", "layered_probe.high")]


def test_every_part_of_matc_is_in_a_layer():
    """A new folder or top-level module named in no layer would be checked by
    no contract: each child of the package is on some line of the layers."""
    try:
        import tomllib
    except ModuleNotFoundError:             # Python 3.10
        import tomli as tomllib
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    contracts = tomllib.loads((root / "pyproject.toml").read_text("utf-8"))["tool"]["importlinter"]["contracts"]
    lines = next(c for c in contracts if c["type"] == "layers")["layers"]
    named = {name.strip() for line in lines for name in line.replace(":", "|").split("|")}
    graph = grimp.build_graph("matc", cache_dir=None)
    children = graph.find_children("matc")
    assert children - named == set(), "in no layer of pyproject.toml's contract"
    assert named - children == set(), "named in the layers but not in matc"


def test_the_commands_the_server_and_the_build_reach_engines_and_images_through_the_run_layer():
    """pyproject's "through-the-run-layer" contract holds for all three (issue
    21): none of their modules imports matc.engines or matc.imageio itself;
    what they need of them, matc.run names (matc.run.bands, matc.run.image_kinds)."""
    try:
        import tomllib
    except ModuleNotFoundError:             # Python 3.10
        import tomli as tomllib
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    contracts = tomllib.loads((root / "pyproject.toml").read_text("utf-8"))["tool"]["importlinter"]["contracts"]
    contract = next(c for c in contracts if c["id"] == "through-the-run-layer")
    assert set(contract["source_modules"]) == {"matc.lsp", "matc.commands", "matc.build"}
    assert set(contract["forbidden_modules"]) == {"matc.engines", "matc.imageio"}
    graph = grimp.build_graph("matc", cache_dir=None)

    def inside(module, package):
        return module == package or module.startswith(package + ".")

    direct = sorted(f"{importer} -> {imported}"
                    for importer in graph.modules if any(inside(importer, s) for s in contract["source_modules"])
                    for imported in graph.find_modules_directly_imported_by(importer)
                    if any(inside(imported, f) for f in contract["forbidden_modules"]))
    assert direct == []


def test_no_part_of_matc_imports_a_private_name_of_another():
    """What one package (matc.lsp, matc.readers...) takes from another has a public,
    documented name there: a leading underscore is the module's own (issue 21: the language
    server imported passes.validate._RANGES and system.inputs._EXT)."""
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    found = []
    for path in sorted((root / "matc").rglob("*.py")):
        module = ".".join(path.relative_to(root).with_suffix("").parts)
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if not (isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("matc.")):
                continue
            if node.module.split(".")[:2] == module.split(".")[:2]:
                continue            # within a package (matc.lsp's modules among themselves)
            found += [f"{module}: from {node.module} import {a.name}" for a in node.names
                      if a.name.startswith("_") and not a.name.startswith("__")]
    assert found == []
