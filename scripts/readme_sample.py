"""Regenerate the README's sample output from the tool itself.

Usage: python scripts/readme_sample.py [README.md]

Each block between ``<!-- sample: COMMAND -->`` and ``<!-- /sample -->`` is replaced by a
fenced block of ``$ tiltcli COMMAND`` and what the command prints on stdout (run into a
temporary run directory; ``COLUMNS=100``), so the README shows real output, never a
hand-edited copy.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

BLOCK = re.compile(r"(<!-- sample: (?P<cmd>.+?) -->\n)(?P<body>.*?)(<!-- /sample -->)", re.S)


def run(command: str) -> str:
    """stdout of ``tiltcli COMMAND --out TMP`` with the run directory's path made generic."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        argv = [sys.executable, "-m", "tiltcli", *shlex.split(command), "--out", str(out)]
        env = {**os.environ, "COLUMNS": "100"}
        proc = subprocess.run(argv, capture_output=True, text=True, env=env, check=False)
        text = proc.stdout.replace(str(out), "reports/simulate-transition-...")
    return "\n".join(line.rstrip() for line in text.splitlines())


def main() -> None:
    path = Path(sys.argv[1] if len(sys.argv) > 1 else "README.md")
    text = path.read_text(encoding="utf-8")

    def fill(m: re.Match[str]) -> str:
        cmd = m.group("cmd")
        return f"{m.group(1)}```\n$ tiltcli {cmd}\n{run(cmd)}\n```\n{m.group(4)}"

    path.write_text(BLOCK.sub(fill, text), encoding="utf-8")
    print(f"{path}: {len(BLOCK.findall(text))} sample block(s) regenerated")


if __name__ == "__main__":
    main()
