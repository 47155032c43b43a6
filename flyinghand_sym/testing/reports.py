"""What a written report must not hold: a placeholder where a number or a word belongs (``#`` for a
number, ``None``, ``nan``, ``TODO``, an f-string's unfilled ``{field}``), outside code blocks, code spans
and Markdown headings' markers."""

from __future__ import annotations

import re

# "#" standing alone (not a heading's marker, an anchor, "#2" or "C#"), a missing value's words, an
# unfilled format field (not LaTeX's \dot{V}, M_{ext}, x^{2})
PLACEHOLDER = re.compile(r"(?<![\w#`&])#(?![\w#{])|\bNone\b|\bnan\b|\bTODO\b|\bXXX\b"
                         r"|(?<![\w\\_^])\{[a-z_][\w.]*(?::[^}]*)?\}")


def placeholders(text: str) -> list[tuple[int, str, str]]:
    """The placeholders left in a Markdown report.

    Parameters
    ----------
    text : str
        The report.

    Returns
    -------
    list of (int, str, str)
        Line number, the placeholder and the line's first 100 characters.
    """
    out, fence = [], False
    for i, line in enumerate(text.splitlines(), 1):
        if line.startswith("```"):
            fence = not fence
            continue
        if fence:
            continue
        body = re.sub(r"`[^`]*`", "", re.sub(r"^#+ ", "", line))
        out += [(i, m.group(0), line[:100]) for m in PLACEHOLDER.finditer(body)]
    return out
