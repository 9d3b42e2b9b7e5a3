"""Layering of taichi_flutter/, checked on the source (no import of the package): no import cycle between
its modules (lazy imports inside functions count: they are dependencies too), and no module uses another
module's private names (``from m import _x``, ``m._x``, or ``obj._x`` where ``_x`` is defined only in
other modules). Today's known exceptions are listed with what they wait for; each must still occur (so
that the list shrinks as they are fixed), and nothing new may join them."""

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "taichi_flutter"

#: (module, module) import cycles that wait for work in files owned by another work stream
KNOWN_CYCLES: set = set()

#: (module, private name) uses that wait for the typed interfaces of issue 15 items 1-2 (plan dataclass,
#: recorder buffers owned by the program, public clock and DofMap / StructuralSystem accessors) or for the
#: run-layer refactor
KNOWN_PRIVATE: set = set()


#: private attributes of Taichi's that the package sets on purpose (not names of this package's modules)
EXTERNAL_PRIVATE = {"_is_wrapped_kernel"}  # marks a Python helper as callable in Taichi scope (fem/beam.py)


def _modules():
    mods = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
        mods[".".join(parts)] = path
    return mods


def _is_private(name):
    return name.startswith("_") and not name.startswith("__")


@functools.lru_cache(maxsize=1)
def _analyse():
    """(import edges {module: set of modules}, private uses {(module, name)}, private names defined
    {module: set})."""
    mods = _modules()

    def resolve(name):
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name or None

    trees = {m: ast.parse(p.read_text()) for m, p in mods.items()}
    defined = {}
    for m, tree in trees.items():
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and _is_private(node.name):
                names.add(node.name)
            elif (isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and _is_private(node.attr)
                  and isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")):
                names.add(node.attr)  # an attribute of the module's own objects (not one set on another's)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store) and _is_private(node.id):
                names.add(node.id)
        defined[m] = names
    # private names the package itself gives anything (Taichi's own private attributes are not checked)
    defined_anywhere = set().union(*defined.values()) | {
        node.attr for tree in trees.values() for node in ast.walk(tree)
        if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and _is_private(node.attr)
    } - EXTERNAL_PRIVATE

    edges, private = {}, set()
    for m, tree in trees.items():
        package = m if mods[m].name == "__init__.py" else m.rpartition(".")[0]
        out, module_alias = set(), {}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("taichi_flutter"):
                        out.add(resolve(a.name))
                        if a.asname:
                            module_alias[a.asname] = resolve(a.name)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                if not base.startswith("taichi_flutter"):
                    continue
                for a in node.names:
                    full = f"{base}.{a.name}"
                    if full in mods:
                        out.add(full)
                        module_alias[a.asname or a.name] = full
                    else:
                        out.add(resolve(base))
                        if _is_private(a.name):
                            private.add((m, a.name))
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and _is_private(node.attr)):
                continue
            v = node.value
            if isinstance(v, ast.Name) and v.id in module_alias:
                if module_alias[v.id] != m:
                    private.add((m, node.attr))
            elif isinstance(v, ast.Name) and v.id in ("self", "cls"):
                continue
            elif node.attr in defined_anywhere and node.attr not in defined[m]:
                private.add((m, node.attr))  # an object's private attribute, defined in other modules only
        out.discard(m)
        out.discard(None)
        edges[m] = out
    return edges, private


def _cycles(edges):
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, stack, on_stack, comps, counter = {}, {}, [], set(), [], [0]
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = set()
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.add(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        comps.append(frozenset(comp))
    return comps


def test_no_import_cycle():
    edges, _ = _analyse()
    cycles = set(_cycles(edges))
    assert cycles - KNOWN_CYCLES == set(), "new import cycles: " + "; ".join(" <-> ".join(sorted(c)) for c in
                                                                          cycles - KNOWN_CYCLES)
    assert KNOWN_CYCLES - cycles == set(), f"fixed, remove from KNOWN_CYCLES: {KNOWN_CYCLES - cycles}"


def test_no_private_name_of_another_module():
    _, private = _analyse()
    new = sorted(private - KNOWN_PRIVATE)
    assert not new, f"private names used from another module: {new}"
    assert KNOWN_PRIVATE - private == set(), f"fixed, remove from KNOWN_PRIVATE: {sorted(KNOWN_PRIVATE - private)}"


def test_lower_layers_do_not_import_the_command_line():
    """Only the CLI (cli.py, commands/) imports commands/; study/ in particular uses the neutral
    io/json_output.py."""
    edges, _ = _analyse()
    bad = {(m, t) for m, out in edges.items() for t in out
           if t.startswith("taichi_flutter.commands") and not (m.startswith("taichi_flutter.commands")
                                                               or m == "taichi_flutter.cli")}
    assert not bad, sorted(bad)


def test_model_has_no_solver_code():
    """model/ (data, TOML, validation, ModelBuilder) imports nothing of fem/, time/, frequency/, bridge/."""
    edges, _ = _analyse()
    above = ("taichi_flutter.fem", "taichi_flutter.time", "taichi_flutter.frequency", "taichi_flutter.bridge")
    bad = {(m, t) for m, out in edges.items() if m.startswith("taichi_flutter.model") for t in out
           if t.startswith(above)}
    assert not bad, sorted(bad)


def test_no_long_function_without_a_reason():
    """Issue 15: no function of taichi_flutter/ of more than 120 lines unless a comment starting ``# long
    function:`` within the three lines above its ``def`` (or its decorators) says why."""
    bad = []
    for path in sorted(PACKAGE.rglob("*.py")):
        lines = path.read_text().split("\n")
        for node in ast.walk(ast.parse("\n".join(lines))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.end_lineno - node.lineno >= 120:
                first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                if not any(s.strip().startswith("# long function:") for s in lines[max(first - 4, 0):first - 1]):
                    bad.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name}")
    assert not bad, bad
