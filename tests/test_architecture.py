"""The house rules, read from the source with ast: layers, no cycles, no private imports, only the CLI prints."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PKG = "fatigue_posture"

#: floor of every top-level module or sub-package: a module imports only from lower floors,
#: or from its own package; same-floor imports across packages are allowed only where listed.
FLOORS = {
    "errors": 0,
    "fields": 1,
    "params": 1,
    "io": 1,
    "cache": 1,
    "limits": 0,
    "legacy": 0,
    "interrupts": 0,
    "body": 2,
    "fatigue": 2,
    "subject": 2,
    "niosh": 2,
    "task": 3,
    "schedules": 3,
    "results": 3,
    "lifting": 3,
    "optimize": 4,
    "views": 5,
    "studies": 6,
    "analyses": 6,
    "api": 7,
    "cli": 7,
    "app": 7,
}
SAME_FLOOR_ALLOWED = {("limits", "errors"), ("cache", "io"), ("results", "task"), ("lifting", "task"), ("results", "lifting"), ("results", "schedules"), ("studies", "views"), ("studies", "analyses"), ("cli", "api"), ("cli", "app"), ("app", "api")}
#: modules allowed to print: the command line, and the meshcat bridge subprocess (its URLs on stdout are its protocol)
MAY_PRINT = ("fatigue_posture.cli", "fatigue_posture.views.meshcat_bridge")
MAX_FUNCTION_LINES = 60
#: a ratchet on the package's Python lines (docstrings and blank lines included): 25,925 before issue 25, 26,633 when its
#: rooms landed, 22,159 when it closed (the paper's DH oracle moved to tests/dh_reference); raised to 22,900 by issue 26 (about
#: 670 lines: every result kind re-derived on load, devices/FIFOs/size caps on files, Task and subject ranges, URDF limits,
#: the app's budgets, turns and 413, signals in native code); 23,000 by issue 27 (about 70 lines: the figures' legends, a list
#: sweep's line plot, the level box in 3D, workers that never import the caller's script, inline figures in Jupyter; the docs'
#: generators live in docs/_hooks); 24,000 by issue 28 (about 990 lines: the per-user cache and what it keeps, the deferred IPOPT
#: solver, the lift's per-sample derivatives, coarse-to-fine solve and active set of clearance rows, the app's worker pool).
#: Lower it as the source shrinks.
MAX_SOURCE_LINES = 24_000


def modules() -> dict[str, Path]:
    out = {}
    for p in (SRC / PKG).rglob("*.py"):
        name = ".".join(p.relative_to(SRC).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = p
    return out


def imports(name: str, path: Path):
    """(imported module, imported names, lineno) of every import in ``path``, relative ones resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            yield base, [a.name for a in node.names], node.lineno
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, [], node.lineno


def top(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == PKG and len(parts) > 1 else None


MODS = modules()


def resolve(base: str, names: list[str]) -> set[str]:
    """The package modules an import statement depends on."""
    out = set()
    for n in names or [""]:
        cand = f"{base}.{n}" if n else base
        if cand in MODS:
            out.add(cand)
        elif base in MODS:
            out.add(base)
    return out


def graph() -> dict[str, set[str]]:
    g = {}
    for name, path in MODS.items():
        deps = set()
        for base, names, _ in imports(name, path):
            if base.startswith(PKG):
                deps |= resolve(base, names)
        g[name] = {d for d in deps if d != name and not name.startswith(d + ".") and d != PKG}
    return g


def test_every_module_has_a_floor():
    missing = {top(m) for m in MODS if top(m) and top(m) not in FLOORS}
    assert not missing, f"add these to FLOORS: {missing}"


@pytest.mark.slow
def test_layers_are_respected():
    bad = []
    for name, deps in graph().items():
        a = top(name)
        if a is None:
            continue  # the package facade (lazy API) sits above everything
        for d in deps:
            b = top(d)
            if b is None or a == b:
                continue
            if FLOORS[b] > FLOORS[a] or (FLOORS[b] == FLOORS[a] and (a, b) not in SAME_FLOOR_ALLOWED):
                bad.append(f"{name} imports {d} ({a}: floor {FLOORS[a]}, {b}: floor {FLOORS[b]})")
    assert not bad, "\n".join(sorted(bad))


@pytest.mark.slow
def test_views_never_import_the_optimizer_or_the_studies():
    bad = [(n, d) for n, deps in graph().items() if top(n) == "views" for d in deps if top(d) in ("optimize", "studies")]
    assert not bad


@pytest.mark.slow
def test_no_import_cycles():
    g = graph()
    state, stack, cycles = {}, [], []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for d in g.get(n, ()):
            if state.get(d) == 1:
                cycles.append(stack[stack.index(d):] + [d])
            elif d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(g):
        if n not in state:
            visit(n)
    assert not cycles, cycles[:3]


@pytest.mark.slow
def test_no_private_name_is_imported_across_modules():
    bad = []
    for name, path in MODS.items():
        aliases = {}
        for base, names, line in imports(name, path):
            if not base.startswith(PKG):
                continue
            for n in names:
                if n.startswith("_") and n != "__version__" and not n.startswith("__all__"):
                    bad.append(f"{name}:{line} imports {base}.{n}")
                if f"{base}.{n}" in MODS:
                    aliases[n] = f"{base}.{n}"
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
                if node.attr.startswith("_"):
                    bad.append(f"{name}:{node.lineno} uses {aliases[node.value.id]}.{node.attr}")
    assert not bad, "\n".join(bad)


@pytest.mark.slow
def test_only_the_cli_prints():
    bad = []
    for name, path in MODS.items():
        if name.startswith(MAY_PRINT):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
                bad.append(f"{name}:{node.lineno}")
    assert not bad, bad


def test_functions_are_short():
    """Short functions, one idea each: none longer than MAX_FUNCTION_LINES (its docstring not counted)."""
    long = []
    for name, path in MODS.items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                doc = node.body[0]
                if isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant) and isinstance(doc.value.value, str):
                    n -= doc.end_lineno - doc.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{name}:{node.lineno} {node.name} ({n} lines)")
    assert not long, "\n".join(sorted(long))


def test_the_source_stays_within_its_budget():
    """The package's Python source does not grow past its ratchet (MAX_SOURCE_LINES)."""
    n = sum(len(p.read_text(encoding="utf-8").splitlines()) for p in MODS.values())
    assert n <= MAX_SOURCE_LINES, f"src/fatigue_posture has {n} lines of Python"


def test_the_public_api_is_small_and_lazy():
    import subprocess
    import sys

    import fatigue_posture as fp

    assert 12 <= len(fp.__all__) <= 48  # the API functions, every result type, the registry's parts
    for name in fp.__all__:
        assert getattr(fp, name) is not None
    # importing the package does not import the heavy stack (numpy, casadi, pinocchio)
    code = "import sys, fatigue_posture; print(sorted(m for m in ('numpy', 'casadi', 'pinocchio', 'matplotlib') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"
