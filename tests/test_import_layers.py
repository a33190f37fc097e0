"""The import layers of fold_warp: no import circle, no upward import (issue 28).

The graph is read from the source with `ast` (nothing is imported): every ``import fold_warp...`` /
``from fold_warp... import`` and every relative import, at module level and inside functions, in
``fold_warp/`` and in the top-level ``kernels/`` folder (installed as ``fold_warp.kernels``). An edge
goes to the module a name comes from: ``from fold_warp.data import demo`` is an edge to
``fold_warp.data.demo`` (a submodule), ``from fold_warp.data import load_demo`` one to the package
``fold_warp.data`` (its ``__init__``). Importing a submodule runs its package's ``__init__`` too;
that implicit edge is left out (every package would otherwise be a circle with its own submodules).

Four rules:

(a) no circle between files;
(b) no circle between subpackages (``fold_warp.<name>``; a top-level module is its own);
(c) no upward import in the layer order, lowest first (a module may import its own layer and the
    ones below it; `LAYERS` is the table, matched by the longest module-name prefix, so a single
    module can be placed apart from its package);
(d) no private name (``_name``) imported from another module (make it public where it is an API).

The layer order of (c):

     0  base        ``fold_warp`` (the package's ``__init__``), ``kernels`` (fold_warp.kernels),
                    ``geometry``, ``errors``, ``paths``, ``console`` (plain-text formatting),
                    ``nets`` (torch network builders shared by the field encoder and the policies)
     1  assets      the robot hands and the objects as models: designs, MJCF specs, URDF/MJCF
                    loaders, mesh files and ARCTIC's object templates
     2  data        demonstrations: the Demo record, the ARCTIC/DexMachina loaders, the synthetic
                    generator, tasks, demo sources, clips
     3  sim         scenes and the batched MuJoCo-Warp simulator
     4  retarget    human clip -> robot reference, the arm IK (its kinematics reads `sim.scene`'s
                    body-name prefix; nothing below imports it)
     5  field       force field, allocation, field encoder
     6  env         the RL environment
     7  rl          learning: PPO, the policies, the stages, run setup (``rl.setup``), checkpoints,
                    run folders, the logger
     8  eval, export  evaluation; trajectory/USD/video export of a run
     9  train, profiling   orchestration above evaluation (runner, epoch, sweep, pipeline: the
                    training loop calls evaluation); timing of the components
    10  quickstart  the end-to-end demo run
    11  cli         the `fold-warp` command

Why ``assets`` sits below ``data`` (the issue's first sketch had it the other way round): a
demonstration is a recording *of* an object. The synthetic generator builds its sequences from the
built-in objects' geometry (part meshes, signed distances), the DexMachina loader reads the object
folder's URDF and part meshes and falls back on a built-in object's meshes, and a demo source asks
whether a template folder stands for a built-in object: five imports of object models by the
demonstration code. The other way ran a single import: the object-template reader
(``load_vtemplate``), which reads an object model's mesh files and is asset I/O; it lives in
``assets/templates.py`` now.

`test_layers_of` checks each subpackage on its own (the violations whose importing file is in it),
`test_no_layer_violations` the whole tree. Run this file as a script for the full list.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
ROOTS = {"fold_warp": REPO / "fold_warp", "fold_warp.kernels": REPO / "kernels"}

LAYERS = {
    "fold_warp": 0, "fold_warp.kernels": 0, "fold_warp.geometry": 0, "fold_warp.errors": 0,
    "fold_warp.paths": 0, "fold_warp.console": 0, "fold_warp.nets": 0,
    "fold_warp.assets": 1,
    "fold_warp.data": 2,
    "fold_warp.sim": 3,
    "fold_warp.retarget": 4,
    "fold_warp.field": 5,
    "fold_warp.env": 6,
    "fold_warp.rl": 7,
    "fold_warp.eval": 8, "fold_warp.export": 8,
    "fold_warp.train": 9, "fold_warp.profiling": 9,
    "fold_warp.quickstart": 10,
    "fold_warp.cli": 11,
}


def _modules() -> dict:
    """{module name: file} of every .py file of the package (kernels/ as fold_warp.kernels)."""
    mods = {}
    for pkg, root in ROOTS.items():
        for f in sorted(root.rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join([pkg, *parts])] = f
    return mods


def _known(name: str, mods) -> str | None:
    """The longest prefix of dotted `name` that is a module of ours (None: not ours)."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        cand = ".".join(parts[:i])
        if cand in mods:
            return cand
    return None


def import_edges(mods=None, private: list | None = None) -> list:
    """[(importer, imported, 'file:line')] over every import statement of ours, nested ones too;
    `private` (a list) collects (importer, imported, 'file:line', name) of ``from x import _name``."""
    mods = _modules() if mods is None else mods
    edges = []
    for mod, path in mods.items():
        is_pkg = path.name == "__init__.py"
        tree = ast.parse(path.read_text(), filename=str(path))
        rel = path.relative_to(REPO) if path.is_relative_to(REPO) else path
        where = lambda node: f"{rel}:{node.lineno}"  # noqa: E731
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = mod.split(".")
                    base = base if is_pkg else base[:-1]
                    base = base[:len(base) - (node.level - 1)]
                    src = ".".join(base + ([node.module] if node.module else []))
                else:
                    src = node.module or ""
                targets = [f"{src}.{a.name}" if f"{src}.{a.name}" in mods else src for a in node.names]
                if private is not None and _known(src, mods) not in (None, mod):
                    private += [(mod, _known(src, mods), where(node), a.name) for a in node.names
                                if a.name.startswith("_") and not a.name.startswith("__")
                                and f"{src}.{a.name}" not in mods]
            for t in targets:
                dst = _known(t, mods) if t.split(".")[0] == "fold_warp" else None
                if dst is not None and dst != mod and (mod, dst, where(node)) not in edges:
                    edges.append((mod, dst, where(node)))
    return edges


def subpackage(mod: str) -> str:
    """fold_warp.<name> of a module (the top-level modules and the root package are their own)."""
    parts = mod.split(".")
    return ".".join(parts[:2])


def layer(mod: str) -> int | None:
    key = _known(mod, LAYERS) if mod != "fold_warp" else "fold_warp"
    if key == "fold_warp" and mod != "fold_warp":
        return None  # a module not placed in the table (the root's entry is for the root itself)
    return LAYERS.get(key)


def _cycles(nodes, adj) -> list:
    """Strongly connected components of more than one node (Tarjan, iterative)."""
    index, low, on, stack, out, counter = {}, {}, set(), [], [], [0]
    for start in sorted(nodes):
        if start in index:
            continue
        work = [(start, iter(sorted(adj.get(start, ()))))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter[0]
                    counter[0] += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(adj.get(nxt, ())))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def violations(edges=None) -> list:
    """[(importer, rule, 'file:line  a -> b')]: each edge inside a file circle, each edge (between
    files) inside a subpackage circle, each upward edge, and each module the layer table misses."""
    mods = _modules()
    private = []
    if edges is None:
        edges = import_edges(mods, private)
    out = [(a, "private name", f"{w}  {a} imports {name} from {b}") for a, b, w, name in private]
    adj = defaultdict(set)
    for a, b, _ in edges:
        adj[a].add(b)
    for comp in _cycles(set(mods), adj):
        members = set(comp)
        for a, b, w in edges:
            if a in members and b in members:
                out.append((a, "file circle", f"{w}  {a} -> {b}  (circle: {', '.join(comp)})"))
    sadj = defaultdict(set)
    for a, b, _ in edges:
        if subpackage(a) != subpackage(b):
            sadj[subpackage(a)].add(subpackage(b))
    # a subpackage circle is reported by the edges in it that do not go down the layer order (a
    # circle has at least one); those going up are named so
    in_circle = set()
    for comp in _cycles({subpackage(m) for m in mods}, sadj):
        members = set(comp)
        for a, b, w in edges:
            la, lb = layer(a), layer(b)
            if (subpackage(a) != subpackage(b) and subpackage(a) in members and subpackage(b) in members
                    and not (la is not None and lb is not None and lb < la)):
                in_circle.add((a, b, w))
                up = f" (upward: layer {la} -> {lb})" if la is not None and lb is not None and lb > la else ""
                out.append((a, "subpackage circle", f"{w}  {a} -> {b}{up}  (circle: {', '.join(comp)})"))
    for m in mods:
        if layer(m) is None:
            out.append((m, "no layer", f"{mods[m].relative_to(REPO)}  {m} is in no layer of LAYERS"))
    for a, b, w in edges:
        la, lb = layer(a), layer(b)
        if la is not None and lb is not None and lb > la and (a, b, w) not in in_circle:
            out.append((a, "upward", f"{w}  {a} (layer {la}) -> {b} (layer {lb})"))
    return out


def _report(found) -> str:
    return "\n".join(f"[{rule}] {text}" for _, rule, text in found)


SUBPACKAGES = sorted({subpackage(m) for m in _modules()})


@pytest.mark.parametrize("pkg", SUBPACKAGES)
def test_layers_of(pkg):
    """The violations whose importing file is in `pkg` (the subpackage's own share)."""
    found = [v for v in violations() if subpackage(v[0]) == pkg]
    assert not found, f"{len(found)} import-layer violations from {pkg}:\n" + _report(found)


def test_no_layer_violations():
    found = violations()
    assert not found, f"{len(found)} import-layer violations:\n" + _report(found)


def test_checker_finds_what_it_should():
    """The checker on a hand-made graph: a file circle, a subpackage circle, an upward edge."""
    edges = [("fold_warp.data.arctic", "fold_warp.data.synthetic", "a:1"),
             ("fold_warp.data.synthetic", "fold_warp.data.arctic", "b:2"),
             ("fold_warp.assets.objects", "fold_warp.data.demo", "c:3")]
    found = violations(edges)
    rules = sorted({(v[1], v[2].split()[0]) for v in found})
    assert rules == [("file circle", "a:1"), ("file circle", "b:2"), ("upward", "c:3")]
    sub = [("fold_warp.sim.scene", "fold_warp.env.state", "d:4"), ("fold_warp.env.state", "fold_warp.sim.batch", "e:5")]
    # a subpackage circle is named by its edge against the order (sim -> env), not by env -> sim
    assert [(v[1], v[2].split()[0]) for v in violations(sub)] == [("subpackage circle", "d:4")]
    # the real tree: kernels/ as fold_warp.kernels, a submodule named in `from` is the target, imports
    # inside functions are read
    edges = {(a, b) for a, b, _ in import_edges()}
    assert ("fold_warp.kernels.qp_ipm", "fold_warp.kernels.qp_solver") in edges
    assert ("fold_warp.data.synthetic", "fold_warp.data.human_hand") in edges
    assert ("fold_warp.cli", "fold_warp.assets.build") in edges  # imported inside cmd_assets_build


def test_checker_reads_relative_imports(tmp_path):
    pkg = tmp_path / "fold_warp"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "errors.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from . import a\n")
    (pkg / "sub" / "a.py").write_text("from .b import x\n\n\ndef f():\n    from ..errors import E\n")
    (pkg / "sub" / "b.py").write_text("from .. import errors\nimport fold_warp.sub.a\nfrom .a import _f, f\n")
    mods = {"fold_warp": pkg / "__init__.py", "fold_warp.errors": pkg / "errors.py",
            "fold_warp.sub": pkg / "sub" / "__init__.py", "fold_warp.sub.a": pkg / "sub" / "a.py",
            "fold_warp.sub.b": pkg / "sub" / "b.py"}
    private = []
    got = sorted((a, b, w.rsplit(":", 1)[1]) for a, b, w in import_edges(mods, private))
    assert got == [("fold_warp.sub", "fold_warp.sub.a", "1"), ("fold_warp.sub.a", "fold_warp.errors", "5"),
                   ("fold_warp.sub.a", "fold_warp.sub.b", "1"), ("fold_warp.sub.b", "fold_warp.errors", "1"),
                   ("fold_warp.sub.b", "fold_warp.sub.a", "2"), ("fold_warp.sub.b", "fold_warp.sub.a", "3")]
    assert [(a, b, name) for a, b, _, name in private] == [("fold_warp.sub.b", "fold_warp.sub.a", "_f")]


if __name__ == "__main__":
    print(_report(violations()) or "no violations")
