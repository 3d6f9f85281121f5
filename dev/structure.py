#!/usr/bin/env python3
"""Structural facts of the crate: lines per folder (tests excluded), the
longest functions, and the file-level import graph (two-file cycles and edges
between layers that must not exist).

    python3 dev/structure.py            # from the repository root
    python3 dev/structure.py --json     # the same facts as JSON

Files are modules as rustc sees them (`src/a/b.rs` and `src/a/b/mod.rs` are
`a::b`). An import is any `crate::x::y` path (in `use` lines or inline); it
names the longest module prefix that exists. `#[cfg(test)]` modules and
`tests.rs` files are left out of every count, because tests may reach across
layers. The layer order is core < learn < plot < paper < scenario < systems < api < report.
"""

import json
import re
import sys
from pathlib import Path

SRC = Path("src")
# An edge from a layer to one listed after it points upward and is a defect.
LAYERS = ["core", "learn", "plot", "paper", "scenario", "systems", "api", "report"]


def module_of(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] in ("mod", "lib", "main"):
        parts = parts[:-1]
    return "::".join(parts)


def strip_tests(text: str) -> str:
    """The text without `#[cfg(test)] mod x { ... }` blocks."""
    out, i = [], 0
    pattern = re.compile(r"#\[cfg\(test\)\]\s*(pub(\(crate\))?\s+)?mod\s+\w+\s*\{")
    while True:
        m = pattern.search(text, i)
        if not m:
            out.append(text[i:])
            return "".join(out)
        out.append(text[i : m.start()])
        depth, j = 1, m.end()
        while depth and j < len(text):
            depth += {"{": 1, "}": -1}.get(text[j], 0)
            j += 1
        i = j


def strip_comments(text: str) -> str:
    """The text without `//` comments (doc links are not imports)."""
    return re.sub(r"//[^\n]*", "", text)


def functions(text: str):
    """(name, lines) of every `fn` with a body, by brace matching."""
    lines = text.split("\n")
    starts = [0]
    for line in lines:
        starts.append(starts[-1] + len(line) + 1)
    for m in re.finditer(r"\bfn\s+(\w+)", text):
        open_at = text.find("{", m.end())
        semi = text.find(";", m.end())
        if open_at < 0 or (0 <= semi < open_at):
            continue
        depth, j = 1, open_at + 1
        while depth and j < len(text):
            depth += {"{": 1, "}": -1}.get(text[j], 0)
            j += 1
        first = text.count("\n", 0, m.start())
        last = text.count("\n", 0, j)
        yield m.group(1), last - first + 1


def main() -> None:
    files = {}
    for path in sorted(SRC.rglob("*.rs")):
        if path.name == "tests.rs":
            continue
        files[module_of(path)] = (path, strip_comments(strip_tests(path.read_text())))
    modules = set(files)

    def resolve(p: str):
        parts = p.split("::")
        for k in range(len(parts), 0, -1):
            cand = "::".join(parts[:k])
            if cand in modules:
                return cand
        return None

    edges = set()
    for mod, (_, text) in files.items():
        for m in re.finditer(r"(?:crate|feasible)::((?:\w+::)*\w+)", text):
            target = resolve(m.group(1))
            if target and target != mod and not mod.startswith(target + "::") and target != "":
                edges.add((mod, target))
        # `use crate::x::{a, b::c}` groups: each name inside the braces.
        for m in re.finditer(r"(?:crate|feasible)::((?:\w+::)*)\{([^}]*)\}", text):
            for name in re.findall(r"(\w+(?:::\w+)*)", m.group(2)):
                target = resolve(m.group(1) + name)
                if target and target != mod and not mod.startswith(target + "::"):
                    edges.add((mod, target))
    cycles = sorted({tuple(sorted((a, b))) for a, b in edges if (b, a) in edges})

    def layer(mod: str):
        top = mod.split("::")[0]
        return LAYERS.index(top) if top in LAYERS else None

    upward = sorted(
        (a, b)
        for a, b in edges
        if layer(a) is not None and layer(b) is not None and layer(a) < layer(b)
    )

    per_folder = {}
    for mod, (path, text) in files.items():
        top = path.relative_to(SRC).parts[0]
        top = top[:-3] if top.endswith(".rs") else top
        per_folder[top] = per_folder.get(top, 0) + text.count("\n")
    fns = sorted(
        ((n, name, mod) for mod, (_, text) in files.items() for name, n in functions(text)),
        reverse=True,
    )
    big_files = sorted(
        ((text.count("\n"), str(path)) for path, text in files.values()), reverse=True
    )
    facts = {
        "lines_without_tests": per_folder,
        "longest_functions": [{"lines": n, "fn": f"{mod}::{name}"} for n, name, mod in fns[:10]],
        "functions_over_80_lines": sum(1 for n, _, _ in fns if n > 80),
        "largest_files": [{"lines": n, "file": f} for n, f in big_files[:10]],
        "two_file_cycles": [list(c) for c in cycles],
        "upward_edges": [list(e) for e in upward],
    }
    if "--json" in sys.argv:
        print(json.dumps(facts, indent=2))
        return
    print("lines without tests:", ", ".join(f"{k} {v}" for k, v in sorted(per_folder.items())))
    print("longest functions:")
    for f in facts["longest_functions"]:
        print(f"  {f['lines']:4}  {f['fn']}")
    print("functions over 80 lines:", facts["functions_over_80_lines"])
    print("largest files:")
    for f in facts["largest_files"]:
        print(f"  {f['lines']:4}  {f['file']}")
    print("two-file import cycles:", cycles or "none")
    print("upward edges (layer order " + " < ".join(LAYERS) + "):", upward or "none")


if __name__ == "__main__":
    main()
