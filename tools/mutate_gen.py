"""Mutants drawn, not chosen: a systematic generator for ``tools/mutate.py`` (standard library only).

Every candidate is one exact edit: (file, line, col, original text -> mutated text), with ``line``
1-based and ``col`` the 0-based character offset of the original text in that line.  The candidate
set is a pure function of the source tree, so a seeded sample (``sample``) is reproducible.

Python modules (``ast``), operator classes:

* ``cmp``     comparison flips ``<``/``<=``, ``>``/``>=``, ``==``/``!=``
* ``index``   off-by-one (+1 and -1) on an integer constant used as a subscript or slice bound
* ``swap``    two adjacent positional arguments of a call swapped (when their texts differ; not a literal
              against another kind of argument, not the symmetric ``min``/``max``/``fmin``/... )
* ``kwarg``   one keyword argument of a call dropped
* ``const``   a number changed (int + 1, float x 2, 0.0 -> 1.0), ``True`` <-> ``False``
* ``stmt``    a simple statement (expression, assignment, return, raise, assert, ...) -> ``pass``
* ``ifbody``  the body of an ``if`` branch -> ``pass``
* ``bool``    ``and`` <-> ``or``
* ``neg``     a unary minus dropped

Not mutated: strings (docstrings, messages), annotations, imports, ``__repr__``, the arguments of an
exception constructor (its message), f-strings, ``if __name__ == "__main__"`` and any line carrying
``# pragma: no mutate``.

C templates (regular expressions, per line, comments / preprocessor lines / string literals left
alone): ``c-cmp`` (``<``/``<=``, ``>``/``>=``), ``c-arith`` (binary `` + ``/`` - ``, ``+=``/``-=``),
``c-index`` (an integer array index +1 / -1, declarations left alone), ``c-bool`` (``&&``/``||``).
"""
from __future__ import annotations

import ast
import random
import re
from dataclasses import dataclass
from pathlib import Path

PY_ROOTS = ("hsv_casadi", "allocation", "trim", "sims")
C_GLOBS = ("hsv_casadi/**/*templates/*.c", "hsv_casadi/**/*templates/*.c.in", "hsv_casadi/**/*templates/*.h.in",
           "sims/**/templates/*.c")
PRAGMA = "pragma: no mutate"
MIN_PER_PACKAGE = 12  # at least this many per package (or all of its candidates)


@dataclass(frozen=True)
class Candidate:
    id: str
    file: str
    line: int
    col: int
    old: str
    new: str
    op: str
    toplevel: bool = False  # runs at import (module or class body, decorators, defaults), not in a call

    def apply(self, source: str) -> str:
        """The mutated source; ValueError if the original text is not at (line, col)."""
        off = _line_offsets(source)[self.line - 1] + self.col
        if source[off:off + len(self.old)] != self.old:
            raise ValueError(f"{self.id}: {self.old!r} not found at {self.file}:{self.line}:{self.col}")
        return source[:off] + self.new + source[off + len(self.old):]

    @property
    def last_line(self) -> int:
        return self.line + self.old.count("\n")

    def describe(self) -> str:
        o, n = self.old.strip(), self.new.strip()
        short = (lambda s: s if len(s) <= 70 else s[:67] + "...")
        return f"{self.op}: {short(o)!r} -> {short(n)!r}"


def package_of(file: str) -> str:
    """The package a file is scored in: C templates, hsv_casadi/<sub> (or hsv_casadi top level), allocation, trim, sims."""
    if file.endswith((".c", ".c.in", ".h.in")):
        return "C templates"
    parts = file.split("/")
    if parts[0] == "hsv_casadi":
        return "hsv_casadi/" + parts[1] if len(parts) > 2 else "hsv_casadi (top level)"
    return parts[0]


def _line_offsets(source: str) -> list:
    offs, n = [0], 0
    for line in source.splitlines(keepends=True):
        n += len(line)
        offs.append(n)
    return offs


class _Src:
    """Byte-offset (ast) to character-offset conversion of one source file."""

    def __init__(self, text: str):
        self.text = text
        self.lines = text.splitlines(keepends=True)
        self.offs = _line_offsets(text)

    def off(self, lineno: int, col_bytes: int) -> int:
        line = self.lines[lineno - 1]
        return self.offs[lineno - 1] + len(line.encode()[:col_bytes].decode(errors="replace"))

    def start(self, node) -> int:
        return self.off(node.lineno, node.col_offset)

    def end(self, node) -> int:
        return self.off(node.end_lineno, node.end_col_offset)

    def pos(self, off: int) -> tuple:
        """(line, col) of a character offset."""
        lo, hi = 0, len(self.offs) - 1
        while lo < hi:
            mid = (lo + hi + 1) // 2
            if self.offs[mid] <= off:
                lo = mid
            else:
                hi = mid - 1
        return lo + 1, off - self.offs[lo]


_CMP = {ast.Lt: ("<", "<="), ast.LtE: ("<=", "<"), ast.Gt: (">", ">="), ast.GtE: (">=", ">"),
        ast.Eq: ("==", "!="), ast.NotEq: ("!=", "==")}
_SIMPLE_STMTS = (ast.Expr, ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Return, ast.Raise, ast.Assert,
                 ast.Delete)


# calls whose two arguments are of different kinds by definition (object, type / name, ...), and the
# symmetric functions of two numbers (a swap there changes at most which NaN comes out)
_NO_SWAP = {"isinstance", "issubclass", "getattr", "setattr", "hasattr", "delattr", "field", "replace",
            "min", "max", "fmin", "fmax", "minimum", "maximum", "hypot", "add", "multiply", "isclose", "allclose",
            "array_equal"}


def _is_docstring(stmt) -> bool:
    return isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant) and isinstance(stmt.value.value, str)


def _call_name(call) -> str:
    f = call.func
    return f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""


def _is_exception_call(node) -> bool:
    return isinstance(node, ast.Call) and re.search(r"(Error|Exception|Warning|Exit)$", _call_name(node)) is not None


def _is_main_guard(node) -> bool:
    return (isinstance(node, ast.If) and isinstance(node.test, ast.Compare)
            and isinstance(node.test.left, ast.Name) and node.test.left.id == "__name__")


def _excluded_nodes(tree) -> set:
    """ids of the nodes (and all below them) that are never mutated."""
    out = set()

    def mark(n):
        for sub in ast.walk(n):
            out.add(id(sub))

    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if node.name == "__repr__":
                mark(node)
                continue
            if node.returns is not None:
                mark(node.returns)
            for a in node.args.args + node.args.kwonlyargs + node.args.posonlyargs + [node.args.vararg, node.args.kwarg]:
                if a is not None and a.annotation is not None:
                    mark(a.annotation)
        elif isinstance(node, ast.AnnAssign):
            mark(node.annotation)
        elif isinstance(node, (ast.Import, ast.ImportFrom, ast.JoinedStr)):
            mark(node)
        elif _is_exception_call(node):
            mark(node)
        elif _is_main_guard(node):
            mark(node)
        elif isinstance(node, ast.Call) and _call_name(node) == "TypeVar":
            mark(node)
    return out


def _py_candidates(rel: str, text: str) -> list:
    src = _Src(text)
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return []
    skip = _excluded_nodes(tree)
    pragma_lines = {i + 1 for i, ln in enumerate(src.lines) if PRAGMA in ln}
    raw = []  # (start_offset, old, new, op)

    def add(start, old, new, op):
        if old != new and text[start:start + len(old)] == old:
            raw.append((start, old, new, op))

    docstrings = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and _is_docstring(body[0]):
            docstrings.add(id(body[0]))

    subscript_consts = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Subscript):
            parts = node.slice.elts if isinstance(node.slice, ast.Tuple) else [node.slice]
            for p in parts:
                for q in ([p.lower, p.upper, p.step] if isinstance(p, ast.Slice) else [p]):
                    neg = isinstance(q, ast.UnaryOp) and isinstance(q.op, ast.USub)
                    c = q.operand if neg else q
                    if isinstance(c, ast.Constant) and type(c.value) is int:
                        subscript_consts.add(id(c))
                        s, e = src.start(q), src.end(q)
                        v = -c.value if neg else c.value
                        add(s, text[s:e], str(v + 1), "index")
                        add(s, text[s:e], str(v - 1), "index")

    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Compare):
            prev = node.left
            for op, comp in zip(node.ops, node.comparators):
                if type(op) in _CMP:
                    o, n = _CMP[type(op)]
                    a, b = src.end(prev), src.start(comp)
                    gap = text[a:b]
                    k = gap.find(o)
                    # the operator itself, not a longer one ("<" inside "<=")
                    while k >= 0 and gap[k:k + len(o) + 1] in ("<=", ">=", "==", "!=") and len(o) == 1:
                        k = gap.find(o, k + 1)
                    if k >= 0:
                        add(a + k, o, n, "cmp")
                prev = comp
        elif isinstance(node, ast.BoolOp) and len(node.values) >= 2:
            o, n = ("and", "or") if isinstance(node.op, ast.And) else ("or", "and")
            a, b = src.end(node.values[0]), src.start(node.values[1])
            k = text[a:b].find(o)
            if k >= 0:
                add(a + k, o, n, "bool")
        elif isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            s = src.start(node)
            if text[s] == "-" and id(node.operand) not in subscript_consts:
                add(s, "-", "", "neg")
        elif isinstance(node, ast.Constant) and id(node) not in subscript_consts:
            v = node.value
            s, e = src.start(node), src.end(node)
            if isinstance(v, bool):
                add(s, text[s:e], "False" if v else "True", "const")
            elif type(v) is int:
                add(s, text[s:e], str(v + 1), "const")
            elif type(v) is float:
                add(s, text[s:e], repr(v * 2) if v != 0.0 else "1.0", "const")
        elif isinstance(node, ast.Call):
            args = node.args
            if not any(isinstance(a, ast.Starred) for a in args) and _call_name(node) not in _NO_SWAP:
                for i in range(len(args) - 1):
                    a1, a2 = args[i], args[i + 1]
                    if (isinstance(a1, ast.Constant) or isinstance(a2, ast.Constant)) and not (
                            isinstance(a1, ast.Constant) and isinstance(a2, ast.Constant)
                            and type(a1.value) is type(a2.value)):
                        continue  # a literal swapped with something of another type: not "the same type"
                    s1, e1, s2, e2 = src.start(args[i]), src.end(args[i]), src.start(args[i + 1]), src.end(args[i + 1])
                    t1, t2 = text[s1:e1], text[s2:e2]
                    if t1 != t2:
                        add(s1, text[s1:e2], t2 + text[e1:s2] + t1, "swap")
            elems = sorted([(src.start(a), src.end(a)) for a in args]
                           + [(src.start(k), src.end(k)) for k in node.keywords])
            for kw in node.keywords:
                if kw.arg is None:
                    continue
                s, e = src.start(kw), src.end(kw)
                i = elems.index((s, e))
                if i > 0:
                    add(elems[i - 1][1], text[elems[i - 1][1]:e], "", "kwarg")
                elif i + 1 < len(elems):
                    add(s, text[s:elems[i + 1][0]], "", "kwarg")
                else:
                    add(s, text[s:e], "", "kwarg")
        if isinstance(node, ast.If) and id(node) not in skip:
            s, e = src.start(node.body[0]), src.end(node.body[-1])
            if not (len(node.body) == 1 and isinstance(node.body[0], ast.Pass)):
                add(s, text[s:e], "pass", "ifbody")
        body = getattr(node, "body", None)
        if isinstance(body, list):
            for field in ("body", "orelse", "finalbody"):
                for stmt in getattr(node, field, None) or []:
                    if (isinstance(stmt, _SIMPLE_STMTS) and id(stmt) not in skip and id(stmt) not in docstrings
                            and not (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant))
                            and not (isinstance(stmt, ast.AnnAssign) and stmt.value is None)):  # a field declaration
                        s, e = src.start(stmt), src.end(stmt)
                        add(s, text[s:e], "pass", "stmt")

    bodies = [(src.start(n.body[0]), src.end(n.body[-1])) for n in ast.walk(tree)
              if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]
    out, seen = [], {}
    for start, old, new, op in sorted(set(raw)):
        line, col = src.pos(start)
        last = line + old.count("\n")
        if any(ln in pragma_lines for ln in range(line, last + 1)):
            continue
        key = (line, op)
        n = seen.get(key, 0)
        seen[key] = n + 1
        mod = rel[:-3].replace("/", ".")
        top = not any(a <= start < b for a, b in bodies)
        out.append(Candidate(f"gen-{mod}-{line}-{op}-{n}", rel, line, col, old, new, op, top))
    return out


_C_DECL = re.compile(r"^\s*(?:static\s+|const\s+|extern\s+)*(?:unsigned\s+)?"
                     r"(?:double|float|int|long|char|short|casadi_real|casadi_int|size_t|\w+_t|fmi2\w+)\s+\**\w+\s*\[")
_C_OPS = (
    ("c-cmp", re.compile(r"(?<![<>=!\-])<=(?!=)"), lambda m: "<"),
    ("c-cmp", re.compile(r"(?<![<>=!\-])<(?![<=])"), lambda m: "<="),
    ("c-cmp", re.compile(r"(?<![<>=!\-])>=(?!=)"), lambda m: ">"),
    ("c-cmp", re.compile(r"(?<![<>=!\-])>(?![>=])"), lambda m: ">="),
    ("c-arith", re.compile(r"(?<=[\w)\]] )\+(?= [\w(])"), lambda m: "-"),
    ("c-arith", re.compile(r"(?<=[\w)\]] )-(?= [\w(])"), lambda m: "+"),
    ("c-arith", re.compile(r"(?<= )\+=(?= )"), lambda m: "-="),
    ("c-arith", re.compile(r"(?<= )-=(?= )"), lambda m: "+="),
    ("c-bool", re.compile(r"&&"), lambda m: "||"),
    ("c-bool", re.compile(r"\|\|"), lambda m: "&&"),
)
_C_INDEX = re.compile(r"(?<=[\w\]])\[(\d+)\]")


def _c_code_mask(line: str, in_comment: bool) -> tuple:
    """The line with comments and string / char literals blanked (same length), and the comment state after it."""
    out, i = [], 0
    while i < len(line):
        if in_comment:
            j = line.find("*/", i)
            if j < 0:
                out.append(" " * (len(line) - i))
                return "".join(out), True
            out.append(" " * (j + 2 - i))
            i, in_comment = j + 2, False
        elif line.startswith("/*", i):
            in_comment = True
        elif line.startswith("//", i):
            out.append(" " * (len(line) - i))
            break
        elif line[i] in "\"'":
            q, j = line[i], i + 1
            while j < len(line) and line[j] != q:
                j += 2 if line[j] == "\\" else 1
            out.append(" " * (min(j, len(line) - 1) + 1 - i))
            i = j + 1
        else:
            out.append(line[i])
            i += 1
    return "".join(out)[:len(line)].ljust(len(line)), in_comment


def _c_candidates(rel: str, text: str) -> list:
    out, in_comment = [], False
    stem = rel.split("/")[-1].split(".")[0]
    for lineno, line in enumerate(text.splitlines(), 1):
        code, in_comment = _c_code_mask(line, in_comment)
        if PRAGMA in line or code.lstrip().startswith("#") or not code.strip():
            continue
        found = []
        for op, rx, repl in _C_OPS:
            for m in rx.finditer(code):
                found.append((m.start(), m.group(0), repl(m), op))
        decl = _C_DECL.match(code)
        for m in _C_INDEX.finditer(code):
            if decl and m.start() == decl.end() - 1:
                continue  # an array size, not an index
            v = int(m.group(1))
            for w in (v + 1, v - 1):
                if w >= 0:
                    found.append((m.start(), m.group(0), f"[{w}]", "c-index"))
        seen = {}
        for col, old, new, op in sorted(set(found)):
            n = seen.get(op, 0)
            seen[op] = n + 1
            out.append(Candidate(f"gen-{stem}.c-{lineno}-{op}-{n}", rel, lineno, col, old, new, op))
    return out


def source_files(root: Path) -> list:
    files = []
    for top in PY_ROOTS:
        files += [p for p in (root / top).rglob("*.py")]
    for g in C_GLOBS:
        files += list(root.glob(g))
    return sorted({p.relative_to(root).as_posix() for p in files if "__pycache__" not in p.parts})


def candidates(root: Path, read=None) -> list:
    """Every candidate mutant of the tree, in a fixed order (file, line, col, op)."""
    read = read or (lambda rel: (root / rel).read_text())
    out = []
    for rel in source_files(root):
        text = read(rel)
        out += _c_candidates(rel, text) if rel.endswith((".c", ".c.in", ".h.in")) else _py_candidates(rel, text)
    ids = [c.id for c in out]
    assert len(ids) == len(set(ids)), "duplicate candidate ids"
    return out


def sample(cands: list, n: int, seed: int) -> list:
    """A seeded sample of ``n`` (or more: every package gets at least MIN_PER_PACKAGE) stratified by package.

    Each package gets its share of ``n`` in proportion to its candidate count (largest remainder),
    at least ``MIN_PER_PACKAGE`` (or all its candidates); within a package the mutants are drawn with
    ``random.Random(f"{seed}:{package}")`` from the candidates in their fixed order.
    """
    by_pkg: dict = {}
    for c in cands:
        by_pkg.setdefault(package_of(c.file), []).append(c)
    total = len(cands)
    n = min(n, total)
    quota = {p: n * len(cs) / total for p, cs in by_pkg.items()}
    alloc = {p: int(q) for p, q in quota.items()}
    for p in sorted(by_pkg, key=lambda p: (alloc[p] - quota[p], p))[: n - sum(alloc.values())]:
        alloc[p] += 1
    picked = []
    for p in sorted(by_pkg):
        k = min(len(by_pkg[p]), max(alloc[p], MIN_PER_PACKAGE))
        picked += random.Random(f"{seed}:{p}").sample(by_pkg[p], k)
    return picked
