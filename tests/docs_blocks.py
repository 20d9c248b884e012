"""The runnable blocks of the documentation (README.md and docs/**/*.md), and the matching of their shown output.

A block is a fenced code block. ``console`` blocks hold ``$ `` commands, each followed by the output it must print; a ``python`` block
is a program run on its own in a fresh interpreter, and a ``text`` block right after it is the output it must print. The line before a
block is ``<!-- runtime: ... -->`` (it runs in the suite; the comment states its typical runtime on 2 cores) or
``<!-- not run: reason -->``. Shown output matches as doctest's ELLIPSIS does, line by line: ``...`` in a line matches any text, a line
of only ``...`` any number of lines (none included).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_FENCE = re.compile(r"^```([A-Za-z0-9_+-]*)[^\n]*\n(.*?)^```\s*$", re.M | re.S)
_MARK = re.compile(r"<!--\s*(runtime|not run):\s*(.*?)\s*-->\s*$", re.S)
RUNNABLE = ("console", "python")


@dataclass(frozen=True)
class Block:
    page: str  # path relative to the repository root
    index: int  # the block's number on its page, from 0
    lang: str
    code: str
    mark: str  # "runtime", "not run" or "" (no mark)
    note: str  # the runtime or the reason
    expected: str | None  # a python block's shown output (the text block after it)

    @property
    def id(self) -> str:
        return f"{self.page}#{self.index}"


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def blocks_of(path: Path) -> list[Block]:
    text = path.read_text(encoding="utf-8")
    found = list(_FENCE.finditer(text))
    out = []
    for k, m in enumerate(found):
        before = text[:m.start()].rstrip().rsplit("\n", 1)[-1]
        mark = _MARK.search(before)
        after = found[k + 1] if k + 1 < len(found) else None
        expected = None
        if m.group(1) == "python" and after is not None and after.group(1) == "text" and not text[m.end():after.start()].strip():
            expected = after.group(2)
        out.append(Block(str(path.relative_to(ROOT)), k, m.group(1), m.group(2), mark.group(1) if mark else "",
                         mark.group(2) if mark else "", expected))
    return out


def all_blocks() -> list[Block]:
    return [b for p in pages() for b in blocks_of(p)]


def runnable_blocks() -> list[Block]:
    return [b for b in all_blocks() if b.lang in RUNNABLE and b.mark == "runtime"]


def console_steps(code: str) -> list[tuple[str, str]]:
    """A console block's (command, shown output) pairs."""
    steps: list[tuple[str, list[str]]] = []
    for line in code.splitlines():
        if line.startswith("$ "):
            steps.append((line[2:], []))
        elif steps:
            steps[-1][1].append(line)
        elif line.strip():
            raise ValueError(f"a console block must start with a '$ ' command, not {line!r}")
    return [(cmd, "\n".join(lines)) for cmd, lines in steps]


def _line_matches(pattern: str, line: str) -> bool:
    regex = ".*".join(re.escape(part) for part in pattern.rstrip().split("..."))
    return re.fullmatch(regex, line.rstrip()) is not None


def output_matches(expected: str, actual: str) -> bool:
    """Whether ``actual`` is what ``expected`` shows (doctest ELLIPSIS, line by line; see the module docstring)."""
    exp = expected.strip("\n").splitlines()
    act = actual.rstrip("\n").splitlines()
    # ok[j]: the expected lines from i on match the actual lines from j on (filled from the last expected line back)
    ok = [all(not line.strip() for line in act[j:]) for j in range(len(act) + 1)]
    for i in range(len(exp) - 1, -1, -1):
        if exp[i].strip() == "...":
            ok = [any(ok[j:]) for j in range(len(act) + 1)]
        else:
            ok = [j < len(act) and ok[j + 1] and _line_matches(exp[i], act[j]) for j in range(len(act) + 1)]
    return ok[0]
