"""Markdown to one self-contained HTML page, with markdown-it-py (CommonMark and tables).

Images are embedded as ``data:`` URLs, an image alone in a paragraph becomes a
``<figure>`` with its alt text as caption, and headings get ``id`` anchors.
"""

from __future__ import annotations

import base64
import html
import mimetypes
import re
from pathlib import Path

from markdown_it import MarkdownIt

__all__ = ["markdown_to_html"]

CSS = """
body { font-family: Georgia, 'Times New Roman', serif; max-width: 52em; margin: 2em auto;
       padding: 0 1em; line-height: 1.45; color: #222; }
h1, h2, h3, h4 { font-family: Helvetica, Arial, sans-serif; line-height: 1.2; }
code, pre { font-family: Menlo, Consolas, monospace; font-size: 0.88em; }
pre { background: #f5f5f5; padding: 0.6em 0.8em; overflow-x: auto; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.88em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left; }
th { background: #eee; }
figure { margin: 1.5em 0; text-align: center; }
figure img { max-width: 100%; }
figcaption { font-size: 0.9em; color: #444; text-align: left; margin-top: 0.4em; }
blockquote { border-left: 4px solid #c33; margin: 1em 0; padding: 0.2em 1em; background: #fff5f5; }
"""


def _data_url(path: Path) -> str:
    mime = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _parser(base: Path | None, embed: bool) -> MarkdownIt:
    md = MarkdownIt("commonmark").enable("table")

    def image(self, tokens, idx, options, env):
        tok = tokens[idx]
        src = str(tok.attrGet("src") or "")
        if embed and base is not None and (base / src).is_file():
            src = _data_url(base / src)
        alt = html.escape(self.renderInlineAsText(tok.children or [], options, env))
        return f'<img src="{src}" alt="{alt}">'

    def heading_open(self, tokens, idx, options, env):
        title = tokens[idx + 1].content
        anchor = re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")
        return f'<{tokens[idx].tag} id="{anchor}">'

    md.add_render_rule("image", image)
    md.add_render_rule("heading_open", heading_open)
    return md


def _figures(md: MarkdownIt, tokens, env) -> None:
    """An image alone in a paragraph: the paragraph becomes a figure with a caption."""
    for i in range(len(tokens) - 2):
        p, inline, close = tokens[i], tokens[i + 1], tokens[i + 2]
        kids = inline.children or []
        if p.type == "paragraph_open" and close.type == "paragraph_close" \
                and len(kids) == 1 and kids[0].type == "image":
            caption = md.renderInline(kids[0].content, env)
            p.type, p.tag = "html_block", ""
            p.content = "<figure>" + md.renderer.render(inline.children, md.options, env)
            inline.type, inline.children, inline.content = "html_block", None, ""
            close.type = "html_block"
            close.content = f"<figcaption>{caption}</figcaption></figure>\n"


def markdown_to_html(text: str, base: Path | None = None, embed: bool = True,
                     title: str = "") -> str:
    """One self-contained HTML page from Markdown.

    Parameters
    ----------
    text : str
        Markdown (CommonMark with pipe tables).
    base : Path, optional
        Folder that image paths are relative to.
    embed : bool
        Embed images as ``data:`` URLs (the page is then one file).
    title : str
        The page title (default: the first level-1 heading).
    """
    md = _parser(base, embed)
    env: dict = {}
    tokens = md.parse(text, env)
    _figures(md, tokens, env)
    body = md.renderer.render(tokens, md.options, env)
    if not title:
        title = next((ln[2:].strip() for ln in text.splitlines() if ln.startswith("# ")),
                     "paper")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
            f"{body}</body>\n</html>\n")
