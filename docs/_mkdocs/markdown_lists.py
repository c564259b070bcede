"""mkdocs hook: a list may follow a paragraph line directly, as on GitHub.

The pages are written for GitHub's renderer, where a list can start on the line after a
paragraph. Python-Markdown needs a blank line there, and without it renders the items as
text of the paragraph. This hook adds that blank line before the page is converted, outside
fenced code blocks and never inside a list (nested lists are left to
``mdx_truly_sane_lists``, which takes GitHub's two-space indentation).
"""

from __future__ import annotations

import re

_ITEM = re.compile(r"^(?:[-*+]|\d+\.) ")
_FENCE = re.compile(r"^\s*(```|~~~)")


def blank_line_before_lists(markdown: str) -> str:
    """``markdown`` with a blank line between a paragraph line and a list that follows it."""
    out: list[str] = []
    fenced = in_list = False
    for line in markdown.split("\n"):
        if _FENCE.match(line):
            fenced = not fenced
            in_list = in_list and line.startswith((" ", "\t"))  # a fence at the margin ends it
        elif not fenced and _ITEM.match(line):
            if not in_list and out and out[-1].strip():
                out.append("")
            in_list = True
        elif not fenced and line.strip() and not line.startswith((" ", "\t")):
            # Text at the margin: a lazy continuation of the item above, or, after a blank
            # line, the end of the list.
            in_list = in_list and bool(out and out[-1].strip())
        out.append(line)
    return "\n".join(out)


def on_page_markdown(markdown: str, **kwargs) -> str:
    return blank_line_before_lists(markdown)
