#!/usr/bin/env python3
"""The layout rules of docs/architecture.md, checked: no module cycles in any crate, no source
file over 800 lines, no issue numbers in the repository's code and docs.

    python3 scripts/check_layout.py [--graph CRATE]

Exits 1 naming every cycle (with the names each module takes from the next), every long file
and every line that cites an issue; 0 when the layout holds. `--graph CRATE` prints that
crate's module graph (one `module -> module: names` line per import) and exits.

The module graph is read from the code as text, the way a reader follows imports: every path
that starts at the crate (`crate::a::b`, `super::`, `self::`, and `use` trees of them) is an
edge from the module that writes it to the deepest module the path names. Comments, string
literals and test modules (`#[cfg(test)] mod ...`) are left out: a test may reach anywhere.
A folder's `mod.rs` (and the crate root) re-exporting what its files define (`pub use`,
`pub(crate) use`) is how a folder shows its contents, not a dependency, and is left out too;
any other use of a module, from any file, counts.
"""

from __future__ import annotations

import argparse
import pathlib
import re
import subprocess
import sys

REPO = pathlib.Path(__file__).resolve().parents[1]
MAX_LINES = 800
# Citations of the tracker by number, in any case: the word issue or issues followed by a
# number (with or without a hash sign), or issue, a hyphen and a number. A number means
# nothing to a reader of the repository; a comment says why instead.
ISSUE = re.compile(r"\bissues? #?\d+\b|\bissue-\d+\b", re.IGNORECASE)
# Files whose words are not ours or are about this very rule.
ISSUE_EXEMPT = {"scripts/check_layout.py"}


def crates() -> list[pathlib.Path]:
    return sorted(p.parent for p in (REPO / "crates").glob("*/src") if p.is_dir()) + [REPO]


def module_of(src: pathlib.Path, f: pathlib.Path) -> tuple[str, ...] | None:
    rel = f.relative_to(src)
    parts = list(rel.with_suffix("").parts)
    if parts[0] == "bin":
        return None  # each binary is a crate of its own
    if parts[-1] in ("lib", "main"):
        parts = parts[:-1]
    elif parts[-1] == "mod":
        parts = parts[:-1]
    return tuple(parts)


def strip(text: str) -> str:
    """The code without comments and string literals (their contents become spaces)."""
    out = []
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if text.startswith("//", i):
            j = text.find("\n", i)
            i = n if j < 0 else j
        elif text.startswith("/*", i):
            depth, i = 1, i + 2
            while i < n and depth:
                if text.startswith("/*", i):
                    depth, i = depth + 1, i + 2
                elif text.startswith("*/", i):
                    depth, i = depth - 1, i + 2
                else:
                    i += 1
        elif c == "r" and re.match(r'r#*"', text[i:]) and (i == 0 or not (text[i - 1].isalnum() or text[i - 1] == "_")):
            m = re.match(r'r(#*)"', text[i:])
            end = text.find('"' + m.group(1), i + len(m.group(0)))
            i = n if end < 0 else end + 1 + len(m.group(1))
            out.append('""')
        elif c == '"':
            j = i + 1
            while j < n and text[j] != '"':
                j += 2 if text[j] == "\\" else 1
            out.append('""')
            i = j + 1
        elif c == "'" and re.match(r"'(\\.|[^\\'])'", text[i:]):
            i += len(re.match(r"'(\\.|[^\\'])'", text[i:]).group(0))
        else:
            out.append(c)
            i += 1
    return "".join(out)


def drop_test_modules(code: str) -> str:
    """Removes `#[cfg(test)] mod name { ... }` blocks (brace-matched)."""
    while True:
        m = re.search(r"#\[cfg\(test\)\]\s*(pub(\([a-z]+\))?\s+)?mod\s+\w+\s*\{", code)
        if not m:
            return code
        depth, i = 1, m.end()
        while i < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[i], 0)
            i += 1
        code = code[: m.start()] + code[i:]


def use_paths(tree: str, prefix: str = "") -> list[str]:
    """The paths of a `use` tree: `a::{b, c::{d, e}}` -> a::b, a::c::d, a::c::e."""
    tree = tree.strip()
    depth = 0
    for i, ch in enumerate(tree):
        if ch == "{":
            if depth == 0:
                head = tree[:i].rstrip(":").strip()
                inner = tree[i + 1 : tree.rindex("}")]
                parts, d, start = [], 0, 0
                for k, c in enumerate(inner):
                    d += {"{": 1, "}": -1}.get(c, 0)
                    if c == "," and d == 0:
                        parts.append(inner[start:k])
                        start = k + 1
                parts.append(inner[start:])
                base = f"{prefix}{head}::" if head else prefix
                return [p for part in parts if part.strip() for p in use_paths(part, base)]
            depth += 1
    tree = re.sub(r"\s+as\s+\w+$", "", tree)
    return [f"{prefix}{tree}"] if tree else []


def references(code: str, is_front: bool) -> list[str]:
    """Every crate-relative path the code names (`crate::`, `super::`, `self::`)."""
    paths = []
    for m in re.finditer(r"\b(pub(\([^)]*\))?\s+)?use\s+([^;]+);", code):
        if m.group(1) and is_front:
            continue  # a folder's front door re-exporting its contents
        paths += use_paths(m.group(3))
    body = re.sub(r"\buse\s+[^;]+;", " ", code)
    paths += re.findall(r"\b(?:crate|super|self)(?:::\w+)+", body)
    return [re.sub(r"\s+", "", p) for p in paths if re.match(r"(crate|super|self)::", re.sub(r"\s+", "", p))]


def resolve(path: str, here: tuple[str, ...], is_folder: bool, modules: set[tuple[str, ...]]) -> tuple[str, ...] | None:
    parts = path.split("::")
    if parts[0] == "crate":
        base, rest = (), parts[1:]
    else:
        # `self` is this module; `super` its parent. A file `a/b.rs` is module a::b, whose
        # `super` is a; a folder's mod.rs is the folder itself.
        base = here
        rest = parts
        while rest and rest[0] in ("self", "super"):
            if rest[0] == "super":
                base = base[:-1]
            rest = rest[1:]
    target = base
    for p in rest:
        if target + (p,) in modules:
            target = target + (p,)
        else:
            break
    return target


def graph(src: pathlib.Path) -> dict[tuple[str, ...], dict[tuple[str, ...], set[str]]]:
    files = {}
    for f in sorted(src.rglob("*.rs")):
        if "target" in f.parts:
            continue
        mod = module_of(src, f)
        # A file of tests (`#[cfg(test)] mod tests;`) may reach anywhere, like a test module.
        if mod is not None and f.stem != "tests":
            files[mod] = f
    modules = set(files)
    edges: dict[tuple[str, ...], dict[tuple[str, ...], set[str]]] = {m: {} for m in modules}
    for mod, f in files.items():
        front = f.name in ("mod.rs", "lib.rs", "main.rs")
        code = drop_test_modules(strip(f.read_text()))
        for inner, code in inline_modules(code):
            # Inside `mod inner { ... }`, `super` is this file's module again.
            for path in references(code, front and not inner):
                target = resolve(path, mod + inner, front, modules | {mod + inner})
                edge(edges, mod, target, path)
    return edges


def edge(edges, mod, target, path) -> None:
    if True:
        if True:
            # Itself or one of its inline modules.
            if target is None or target == () or target[: len(mod)] == mod:
                return
            name = path.split("::")[-1]
            edges[mod].setdefault(target, set()).add(name)


def inline_modules(code: str, inner: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], str]]:
    """The code outside inline `mod name { ... }` blocks, and each block's code with its path."""
    out, rest, pos = [], [], 0
    for m in re.finditer(r"\bmod\s+(\w+)\s*\{", code):
        if m.start() < pos:
            continue
        depth, i = 1, m.end()
        while i < len(code) and depth:
            depth += {"{": 1, "}": -1}.get(code[i], 0)
            i += 1
        rest.append(code[pos : m.start()])
        out += inline_modules(code[m.end() : i - 1], inner + (m.group(1),))
        pos = i
    rest.append(code[pos:])
    return [(inner, "".join(rest))] + out


def cycles(edges) -> list[list[tuple[str, ...]]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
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
                out.append(sorted(comp))

    sys.setrecursionlimit(10000)
    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def folder_edges(edges, folder: tuple[str, ...]):
    """The graph among the children of `folder` (its files and subfolders): X -> Y when
    anything in X uses anything in Y. A folder's own mod.rs belongs to no child."""
    k = len(folder)
    out: dict[tuple[str, ...], dict[tuple[str, ...], set[str]]] = {}
    for a, targets in edges.items():
        if len(a) <= k or a[:k] != folder:
            continue
        for b, names in targets.items():
            if len(b) <= k or b[:k] != folder or a[k] == b[k]:
                continue
            out.setdefault(a[: k + 1], {}).setdefault(b[: k + 1], set()).update(f"{'::'.join(a)} uses {n}" for n in names)
    for a in list(out):
        for b in out[a]:
            out.setdefault(b, {})
    return out


def name(crate: pathlib.Path, mod: tuple[str, ...]) -> str:
    return f"{crate.name if crate != REPO else 'aimd'}::{'::'.join(mod) if mod else '(root)'}"


def tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=True).stdout
    return out.split()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--graph", metavar="CRATE", help="print the module graph of crates/CRATE and exit")
    args = ap.parse_args()
    problems = []
    for crate in crates():
        src = crate / "src"
        if not src.is_dir():
            continue
        edges = graph(src)
        if args.graph and crate.name == args.graph:
            for a in sorted(edges):
                for b, names in sorted(edges[a].items()):
                    print(f"{name(crate, a)} -> {name(crate, b)}: {', '.join(sorted(names))}")
            return 0
        where = crate.relative_to(REPO) if crate != REPO else "."
        for comp in cycles(edges):
            lines = [f"module cycle in {where}:"]
            members = set(comp)
            for a in comp:
                for b, names in sorted(edges[a].items()):
                    if b in members:
                        lines.append(f"  {name(crate, a)} -> {name(crate, b)}: {', '.join(sorted(names))}")
            problems.append("\n".join(lines))
        # Folders are modules too: the files and subfolders of each folder use each other
        # one way only.
        folders = {m[:k] for m in edges for k in range(len(m))}
        for folder in sorted(folders):
            fe = folder_edges(edges, folder)
            for comp in cycles(fe):
                lines = [f"cycle between the parts of {name(crate, folder)} in {where}:"]
                members = set(comp)
                for a in comp:
                    for b, names in sorted(fe[a].items()):
                        if b in members:
                            shown = sorted(names)
                            more = f" (and {len(shown) - 4} more)" if len(shown) > 4 else ""
                            lines.append(f"  {name(crate, a)} -> {name(crate, b)}: {'; '.join(shown[:4])}{more}")
                problems.append("\n".join(lines))
        for f in sorted(src.rglob("*.rs")):
            n = len(f.read_text().splitlines())
            if n > MAX_LINES:
                problems.append(f"{f.relative_to(REPO)}: {n} lines (at most {MAX_LINES}: split it along its seams)")
    for rel in tracked():
        if rel in ISSUE_EXEMPT or not re.search(r"\.(rs|py|pyi|md|toml|sh|txt|cff|csv|json)$|(^|/)run$", rel):
            continue
        p = REPO / rel
        try:
            text = p.read_text()
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        for k, line in enumerate(text.splitlines(), 1):
            if ISSUE.search(line):
                problems.append(f"{rel}:{k}: cites an issue number (history goes in commit messages): {line.strip()[:120]}")
    if problems:
        print("\n".join(problems), file=sys.stderr)
        print(f"check_layout: {len(problems)} problem(s)", file=sys.stderr)
        return 1
    print("check_layout: no module cycles, no file over 800 lines, no issue numbers")
    return 0


if __name__ == "__main__":
    sys.exit(main())
