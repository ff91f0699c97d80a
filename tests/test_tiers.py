"""The package's tiers depend one way, bottom to top: a module imports only from its own package
or from a tier below it, never from a peer of its tier or from above; and project modules are
imported at the top of a module, not inside functions (a lazy import hides a cycle), except
where a comment on the line, or above its block of imports, says why (``# lazy: ...``)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "compliant_cell"

#: Bottom to top. Packages in one tier are peers: they do not import each other.
TIERS: tuple[tuple[str, ...], ...] = (
    ("protocol",),  # the wire: messages, keys, sessions; nothing of the project
    ("control",),  # the paper's law, its parameters, presets (configurations A-F), geometry
    ("sim_cell",),  # the simulated cell and its client
    ("learner",),  # learning from demonstration, its file, its service
    ("teleop", "dashboard", "controllers"),  # services of the cell
    ("services",),  # the services as processes: entry points, launcher, fused runner
    ("experiments",),  # episodes, demonstrations, sweeps, the paper's tables
    ("cli",),  # the ``cell`` command
)
TIER_OF = {pkg: i for i, tier in enumerate(TIERS) for pkg in tier}


def _modules() -> list[Path]:
    return sorted(p for p in PACKAGE.rglob("*.py"))


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> list[tuple[ast.stmt, str, bool]]:
    """``(node, absolute module, inside a function)`` of every project import of ``path``."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: list[tuple[ast.stmt, str, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")[: len(package.split(".")) - child.level + 1]
                    module = ".".join(base + ([child.module] if child.module else []))
                    targets = [module] if child.module else [f"{module}.{a.name}"
                                                            for a in child.names]
                else:
                    targets = [child.module or ""]
                found.extend((child, t, in_function) for t in targets)
            elif isinstance(child, ast.Import):
                found.extend((child, a.name, in_function) for a in child.names)
            else:
                visit(child, in_function or isinstance(child, (ast.FunctionDef,
                                                               ast.AsyncFunctionDef)))

    visit(ast.parse(path.read_text()), False)
    return [(n, t, f) for n, t, f in found if t.split(".")[0] == "compliant_cell"]


def _top(module: str) -> str | None:
    """The top-level package of a project module (``None``: the package itself)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_package_has_a_tier():
    packages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and any(p.glob("*.py"))}
    packages |= {p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py"}
    assert packages == set(TIER_OF), "a package without a tier, or a tier without a package"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: _module_name(p))
def test_imports_go_down_only(path):
    own = _top(_module_name(path))
    bad = []
    for node, target, _ in _imports(path):
        other = _top(target)
        if own is None or other is None or other == own:
            continue
        if TIER_OF[other] >= TIER_OF[own]:
            bad.append(f"line {node.lineno}: {target} (tier {TIER_OF[other]}, "
                       f"this is tier {TIER_OF[own]})")
    assert not bad, f"{_module_name(path)} imports from its tier or above: " + "; ".join(bad)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: _module_name(p))
def test_no_function_level_project_imports(path):
    lines = path.read_text().splitlines()
    bad = []
    for node, target, in_function in _imports(path):
        if not in_function:
            continue
        first = node.lineno - 1  # a block of imports shares the comment above it
        while first > 0 and lines[first - 1].strip().startswith(("from ", "import ")):
            first -= 1
        said = " ".join(lines[max(0, first - 1):node.end_lineno])
        if "# lazy:" not in said:
            bad.append(f"line {node.lineno}: {target}")
    assert not bad, (f"{_module_name(path)} imports project modules inside functions "
                     "(move them to the top, or say why with '# lazy: ...'): " + "; ".join(bad))


def test_the_checks_see_a_violation(tmp_path):
    """The checks read relative and absolute imports, at the top and inside functions."""
    pkg = tmp_path / "compliant_cell" / "control"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    mod = pkg / "bad.py"
    mod.write_text("from ..sim_cell import scene\n\ndef f():\n    import compliant_cell.cli\n")
    global PACKAGE
    saved, PACKAGE = PACKAGE, tmp_path / "compliant_cell"
    try:
        found = [(t, f) for _, t, f in _imports(mod)]
    finally:
        PACKAGE = saved
    assert found == [("compliant_cell.sim_cell", False), ("compliant_cell.cli", True)]
