"""The layers of ``vehid/`` (docs/architecture.md), checked on the source: a module imports only
from its own layer or a lower one, and the core never imports the plugins at module level."""

from __future__ import annotations

import ast
from pathlib import Path

VEHID = Path(__file__).resolve().parents[1] / "vehid"

#: Layer of every core module (docs/architecture.md, "Layers").
LAYERS: dict[str, int] = {
    "_validation": 0, "_optional": 0, "_output": 0, "_toml": 0,
    "bridge": 1, "vehicle": 1, "scenario": 1, "solver": 1, "kernel": 1, "reference": 1,
    "measurement": 1, "noise": 1, "record_model": 1, "convergence": 1, "limits": 1,
    "plausibility": 1, "road": 1, "road_settings": 1,
    "parameters": 2, "cases": 2, "objective": 2, "result": 2, "strategy": 2,
    "fisher": 3, "placement": 3, "diagnostics": 3,
    "config": 4, "io": 4, "cli": 4, "cli_records": 4, "cli_road": 4,
}
PLUGINS = ("strategies", "experiments")


def _imports(tree: ast.Module) -> list[tuple[str, bool]]:
    """(imported vehid submodule, at module level?) for every import of ``tree``."""
    top = {id(node) for node in tree.body}
    out: list[tuple[str, bool]] = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:
                names = [node.module or ""] if node.module else [a.name for a in node.names]
            elif node.module and node.module.startswith("vehid."):
                names = [node.module.split(".")[1]]
        elif isinstance(node, ast.Import):
            names = [a.name.split(".")[1] for a in node.names if a.name.startswith("vehid.")]
        out.extend((n.split(".")[0], id(node) in top) for n in names if n)
    return out


def test_every_core_module_has_a_layer() -> None:
    modules = {p.stem for p in VEHID.glob("*.py")} - {"__init__"}
    assert modules == set(LAYERS), f"give these a layer: {sorted(modules ^ set(LAYERS))}"


def test_no_module_imports_a_higher_layer_or_the_plugins_at_module_level() -> None:
    problems = []
    for path in sorted(VEHID.glob("*.py")):
        if path.stem == "__init__":
            continue
        own = LAYERS[path.stem]
        for target, module_level in _imports(ast.parse(path.read_text(encoding="utf-8"))):
            if target in PLUGINS:
                if module_level:
                    problems.append(f"{path.stem} imports vehid.{target} at module level")
                continue
            if target in LAYERS and LAYERS[target] > own:
                problems.append(
                    f"{path.stem} (layer {own}) imports {target} (layer {LAYERS[target]})"
                )
    assert not problems, "; ".join(problems)


def test_the_import_reader_sees_relative_absolute_and_nested_imports() -> None:
    src = (
        "from .fisher import crlb\n"
        "import vehid.objective\n"
        "def f():\n"
        "    from vehid.experiments import runner\n"
        "    from . import cli\n"
    )
    assert _imports(ast.parse(src)) == [
        ("fisher", True), ("objective", True), ("experiments", False), ("cli", False)
    ]
