"""Count the code lines of a package: lines holding a token of a statement or expression,
docstrings and comments excluded (``ast`` finds the docstrings, ``tokenize`` the tokens).

    python scripts/code_lines.py tiltcli        # total, then the ten largest modules
"""

from __future__ import annotations

import ast
import io
import sys
import tokenize
from pathlib import Path

SKIP = {
    tokenize.COMMENT,
    tokenize.NL,
    tokenize.NEWLINE,
    tokenize.INDENT,
    tokenize.DEDENT,
    tokenize.ENDMARKER,
    tokenize.ENCODING,
}


def docstring_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list):
            for stmt in body:
                if (
                    isinstance(stmt, ast.Expr)
                    and isinstance(stmt.value, ast.Constant)
                    and isinstance(stmt.value.value, str)
                ):
                    lines.update(range(stmt.lineno, (stmt.end_lineno or stmt.lineno) + 1))
    return lines


def code_lines(path: Path) -> int:
    text = path.read_text(encoding="utf-8")
    docs = docstring_lines(ast.parse(text))
    lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type in SKIP:
            continue
        for line in range(tok.start[0], tok.end[0] + 1):
            if line not in docs:
                lines.add(line)
    return len(lines)


def main(root: str) -> None:
    counts = {p: code_lines(p) for p in sorted(Path(root).rglob("*.py"))}
    print(f"{sum(counts.values())} code lines in {len(counts)} modules under {root}")
    for path, n in sorted(counts.items(), key=lambda kv: -kv[1])[:10]:
        print(f"{n:6d}  {path}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tiltcli")
