"""Makes every equation, theorem, assumption, remark and algorithm cited in
README.md and docs/*.md a link to its statement in docs/theory.md (run once
after writing docs; crates/fbilc/tests/architecture.rs checks the result).

    python3 tools/link_citations.py
"""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EQ = re.compile(r"(?<!\[)\(([2-5])\.([1-9]\d?)\)(?!\]\()")
WORD = re.compile(r"(?<!\[)\b(Theorem|Assumption|Remark|Algorithm) (\d+)(?:\.(\d+))?(?!\]\()")
ANCHOR = {"Theorem": "theorem", "Assumption": "assumption", "Remark": "remark", "Algorithm": "alg"}


def link_text(text: str, target: str) -> str:
    def eq(m):
        return f"[({m[1]}.{m[2]})]({target}#eq-{m[1]}-{m[2]})"

    def word(m):
        a = ANCHOR[m[1]] + "-" + m[2] + (f"-{m[3]}" if m[3] else "")
        label = f"{m[1]} {m[2]}" + (f".{m[3]}" if m[3] else "")
        return f"[{label}]({target}#{a})"

    return WORD.sub(word, EQ.sub(eq, text))


def link_line(line: str, target: str) -> str:
    parts = line.split("`")
    for i in range(0, len(parts), 2):  # outside inline code
        parts[i] = link_text(parts[i], target)
    return "`".join(parts)


def link_file(path: Path, target: str) -> None:
    out, fenced = [], False
    for line in path.read_text().splitlines(keepends=True):
        if line.lstrip().startswith("```"):
            fenced = not fenced
            out.append(line)
            continue
        out.append(line if fenced else link_line(line, target))
    path.write_text("".join(out))


link_file(ROOT / "README.md", "docs/theory.md")
for p in sorted((ROOT / "docs").glob("*.md")):
    if p.name != "theory.md":
        link_file(p, "theory.md")
