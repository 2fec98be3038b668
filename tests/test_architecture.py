"""The package's layers (docs/architecture.md): no module imports from a layer above its own.

Every module of ``src/reorient`` is parsed (not imported) and every ``import reorient...``
and ``from reorient... import`` in it, type-only imports included, is mapped to the layer
of the module it names. A module may import from its own layer and the layers below.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "reorient"

#: Bottom to top. A name is a module or a subpackage of ``reorient`` (everything under it).
LAYERS: tuple[tuple[str, frozenset[str]], ...] = (
    ("core", frozenset({"", "_moved", "errors", "so3", "limits", "atomic_io", "mujoco_log"})),
    ("model", frozenset({"model"})),
    ("connect", frozenset({"connect"})),
    ("search", frozenset({"search"})),
    ("plans", frozenset({"plans"})),
    ("execution", frozenset({"execution"})),
    ("tools", frozenset({"media", "grasp"})),
    ("studies", frozenset({"studies"})),
    ("cli", frozenset({"commands", "cli"})),
)


def layer_of(dotted: str) -> int:
    """The layer index of ``reorient.<dotted>`` (a module, package or a name in one)."""
    parts = dotted.split(".")
    for depth in range(len(parts), -1, -1):
        head = ".".join(parts[:depth])
        for index, (_, members) in enumerate(LAYERS):
            if head in members:
                return index
    raise KeyError(dotted)


def module_names() -> list[str]:
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names.append(".".join(parts))
    return names


def imported(name: str) -> set[str]:
    """The ``reorient`` names a module imports, relative to the package (``model.hand_model``)."""
    path = PACKAGE.joinpath(*name.split(".")) if name else PACKAGE
    path = path / "__init__.py" if path.is_dir() else path.with_suffix(".py")
    tree = ast.parse(path.read_text())
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "reorient"}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                module = ".".join(["reorient", *base, *([node.module] if node.module else [])])
            else:
                module = node.module or ""
            if module.split(".")[0] == "reorient":
                out |= {f"{module}.{a.name}" for a in node.names}
    return {n.removeprefix("reorient").removeprefix(".") for n in out}


def test_every_module_has_a_layer() -> None:
    missing = []
    for name in module_names():
        try:
            layer_of(name)
        except KeyError:
            missing.append(name)
    assert missing == [], f"modules outside every layer: {missing} (add them to LAYERS)"


@pytest.mark.parametrize("name", module_names())
def test_no_import_from_a_layer_above(name: str) -> None:
    own = layer_of(name)
    above = sorted(
        f"{dep} ({LAYERS[layer_of(dep)][0]})" for dep in imported(name) if layer_of(dep) > own
    )
    assert above == [], f"reorient.{name} ({LAYERS[own][0]}) imports from above: {above}"


def test_the_check_sees_an_upward_import(tmp_path: Path) -> None:
    """A model module importing the search would be caught."""
    tree = ast.parse("from reorient.search.subgoal_planner import Task\nimport reorient.cli\n")
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            names |= {f"{node.module}.{a.name}" for a in node.names}
        elif isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
    layers = {layer_of(n.removeprefix("reorient.")) for n in names}
    assert all(layer > layer_of("model.hand_model") for layer in layers)


def test_top_level_holds_at_most_twelve_modules() -> None:
    top = [p.name for p in PACKAGE.glob("*.py")]
    assert len(top) <= 12, sorted(top)
