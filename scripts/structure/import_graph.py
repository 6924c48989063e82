#!/usr/bin/env python3
"""The workspace's import graph: crates from their manifests, modules from each crate's
`use crate::…`, `crate::…` paths and `super::…` paths. Prints lines per crate and each
crate's share, and fails (exit 1) on a circle between crates or between modules of one crate.

A parent module's `mod` declarations and its `pub use` of its own children (a facade) are
not imports; `#[cfg(test)]` blocks are left out (a test may look anywhere). Usage:
    scripts/structure/import_graph.py [--max-share 0.35]
"""
import argparse
import pathlib
import re
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def crates():
    """(name, directory) of every workspace package with a src/ folder."""
    out = []
    for manifest in sorted(ROOT.glob("crates/*/Cargo.toml")) + [ROOT / "python/Cargo.toml", ROOT / "benches/Cargo.toml"]:
        text = manifest.read_text()
        m = re.search(r'^name\s*=\s*"([^"]+)"', text, re.M)
        if m and (manifest.parent / "src").is_dir():
            out.append((m.group(1), manifest.parent))
    return out


def crate_deps(manifest_dir, names):
    """Workspace crates this one depends on (normal dependencies only)."""
    text = (manifest_dir / "Cargo.toml").read_text()
    deps = set()
    section = None
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("["):
            section = s
            continue
        if section is None or "dev-dependencies" in section or "dependencies" not in section:
            continue
        m = re.match(r"([A-Za-z0-9_-]+)\s*=", s)
        if m and m.group(1) in names:
            deps.add(m.group(1))
    return deps


def strip_tests(text):
    """The file without `#[cfg(test)]` items (a brace-matched block after the attribute)."""
    out, i = [], 0
    for m in re.finditer(r"#\[cfg\(test\)\]", text):
        if m.start() < i:
            continue
        out.append(text[i:m.start()])
        j = text.find("{", m.end())
        if j < 0:
            i = m.end()
            continue
        depth, k = 0, j
        while k < len(text):
            if text[k] == "{":
                depth += 1
            elif text[k] == "}":
                depth -= 1
                if depth == 0:
                    break
            k += 1
        i = k + 1
    out.append(text[i:])
    return "".join(out)


def strip_comments(text):
    text = re.sub(r"//[^\n]*", "", text)
    return re.sub(r"/\*.*?\*/", "", text, flags=re.S)


def module_of(src, path):
    rel = path.relative_to(src).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] in ("lib", "main", "mod"):
        parts = parts[:-1]
    if parts and parts[0] == "bin":
        return None
    return tuple(parts)


def modules(src):
    mods = {}
    for f in sorted(src.rglob("*.rs")):
        m = module_of(src, f)
        if m is not None:
            mods[m] = f
    return mods


def resolve(mods, start):
    """Longest prefix of `start` (a tuple of path segments) that is a module."""
    for n in range(len(start), -1, -1):
        if tuple(start[:n]) in mods:
            return tuple(start[:n])
    return ()


def module_edges(src):
    mods = modules(src)
    edges = {m: set() for m in mods}
    for m, f in mods.items():
        text = strip_comments(strip_tests(f.read_text()))
        children = {c for c in mods if len(c) == len(m) + 1 and c[: len(m)] == m}
        facade = set()
        for pm in re.finditer(r"pub\s+use\s+(?:self::)?([a-z_][a-z0-9_]*)::", text):
            facade.add(m + (pm.group(1),))
        for path in re.findall(r"\bcrate((?:::[a-z_][a-z0-9_]*)+)", text):
            segs = [s for s in path.split("::") if s]
            t = resolve(mods, segs)
            if t != m and not (t in children and t in facade):
                edges[m].add(t)
        for path in re.findall(r"\b((?:super::)+)((?:[a-z_][a-z0-9_]*::?)*)", text):
            ups = path[0].count("super::")
            base = m[: max(len(m) - ups, 0)]
            segs = [s for s in path[1].split("::") if s]
            t = resolve(mods, list(base) + segs)
            if t != m and not (t in children and t in facade):
                edges[m].add(t)
        # A module never imports its own ancestors by declaring them; `use self::child`
        # inside a parent is an edge to the child only when it is not a facade re-export.
        for path in re.findall(r"\buse\s+self::([a-z_][a-z0-9_]*)", text):
            t = m + (path,)
            if t in mods and t not in facade:
                edges[m].add(t)
    return edges


def cycles(edges):
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    sys.setrecursionlimit(10000)
    for v in list(edges):
        if v not in index:
            visit(v)
    return out


def lines(d):
    n = 0
    for f in d.rglob("*.rs"):
        if "target" in f.parts or "fuzz" in f.parts:
            continue
        n += sum(1 for _ in f.open())
    return n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-share", type=float, default=0.35)
    a = ap.parse_args()
    cs = crates()
    names = {n for n, _ in cs}
    graph = {n: crate_deps(d, names) for n, d in cs}
    bad = False
    counts = {n: lines(d) for n, d in cs}
    py = sum(1 for f in (ROOT / "python").rglob("*.py") for _ in f.open())
    total = sum(counts.values()) + py
    print(f"{'crate':<28} {'lines':>7} {'share':>6}")
    for n, _ in sorted(cs, key=lambda c: -counts[c[0]]):
        print(f"{n:<28} {counts[n]:>7} {counts[n] / total:>6.1%}")
    print(f"{'python/ (.py)':<28} {py:>7} {py / total:>6.1%}")
    print(f"{'total':<28} {total:>7}")
    biggest = max(counts, key=counts.get)
    if counts[biggest] / total > a.max_share:
        print(f"FAIL: {biggest} holds {counts[biggest] / total:.1%} of the lines (> {a.max_share:.0%})")
        bad = True
    for comp in cycles(graph):
        print(f"FAIL: crates in a circle: {' -> '.join(sorted(comp))}")
        bad = True
    n_edges = 0
    for n, d in cs:
        e = module_edges(d / "src")
        n_edges += sum(len(v) for v in e.values())
        for comp in cycles(e):
            print(f"FAIL: {n}: modules in a circle: {', '.join('::'.join(c) or 'crate' for c in sorted(comp))}")
            bad = True
    print(f"import graph: {len(cs)} crates, {sum(len(v) for v in graph.values())} crate edges, "
          f"{n_edges} module edges, {'circles found' if bad else 'no circle'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
