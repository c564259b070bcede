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
    """``markdown`` with a blank line between a paragraph line and a list item that follows
    it: before a list, and before an item that follows a second paragraph (or a table) of
    the item above, which Python-Markdown would otherwise read as more of that paragraph."""
    out: list[str] = []
    fenced = in_list = item_has_blocks = False
    for line in markdown.split("\n"):
        previous = out[-1] if out else ""
        if _FENCE.match(line):
            fenced = not fenced
            in_list = in_list and line.startswith((" ", "\t"))  # a fence at the margin ends it
        elif fenced:
            pass
        elif _ITEM.match(line):
            if previous.strip() and (not in_list or item_has_blocks):
                out.append("")
            in_list, item_has_blocks = True, False
        elif not line.strip():
            item_has_blocks = in_list
        elif not line.startswith((" ", "\t")):
            # Text at the margin: a lazy continuation of the item above, or, after a blank
            # line, the end of the list.
            in_list = in_list and bool(previous.strip())
        out.append(line)
    return "\n".join(out)


def on_page_markdown(markdown: str, **kwargs) -> str:
    return blank_line_before_lists(markdown)
