"""Build the paper from the analyses' outputs.

Run::

    python -m paper.build [--quick] [--out DIR] [--from-outputs DIR] [--jobs N]
                          [--walkway-data DIR] [--rerun] [--seed S]

Stages (each timed and printed):

1. **analyses** - run every analysis into ``OUT/outputs/<stage>/``: the
   chapter's figures (``fig3_4``, ``fig5_7``, ``fig9_10``; their runs resume),
   the real walkway data (``walkway_human``; a finished run of the same size
   is reused unless ``--rerun``) and the recovery studies (``recovery``; the
   studies resume). With ``--from-outputs DIR`` nothing runs: the files of
   ``DIR/<stage>/`` are copied into ``OUT/outputs/``.
2. **fill** - ``paper/manuscript.md`` with every placeholder replaced by a
   value from the outputs' JSON and CSV files, written to ``OUT/paper.md``;
   every resolved value is listed in ``OUT/values.json``.
3. **html** - ``OUT/paper.html``, one self-contained file (images embedded).
4. **pdf** - ``OUT/paper.pdf`` if pandoc, wkhtmltopdf or chromium is on the
   ``PATH``; otherwise skipped with a message.

Placeholders (the manuscript has no number typed by hand):

- ``{{ EXPR }}`` or ``{{ EXPR :FORMAT }}``: the value of ``EXPR`` formatted
  with Python's format mini-language (``{{ fig3_4.variance_over_best_fixed :.3f }}``);
  ``{{ EXPR :FORMAT ?? TEXT }}`` writes ``TEXT`` where the value is null or not
  finite (e.g. a correlation a tiny study cannot estimate) and records it as
  a fallback in ``values.json``.
  ``EXPR`` is a key, a number, or keys and numbers joined by ``+ - * /``,
  parentheses and the functions ``abs min max len round finite``; operators
  and parentheses are separated by spaces (keys may hold ``-``).
- a key is ``NAMESPACE.path.to.value`` into one output's JSON (namespaces in
  :data:`STAGES`; a path part may itself hold dots, e.g. ``beta0.1``; list
  items by index), or ``STAGE/FILE.csv[col=value,...].column``, the one row of
  an output CSV matching every ``col=value``.
- ``[[ COND ? TEXT :: OTHER ]]``: ``TEXT`` if ``COND`` (an ``EXPR``, which may
  compare with ``< > <= >= == !=`` and combine with ``and or not``) is true,
  else ``OTHER`` (``:: OTHER`` may be left out). The texts may hold
  placeholders; only the chosen one is filled.
- ``<!-- comments -->`` are dropped.

A key that does not exist, a number that is not finite, a missing output
file or a missing image stops the build with a message naming each of them
(:class:`BuildError`; exit status 2).
"""

from __future__ import annotations

import argparse
import ast
import base64
import html
import json
import math
import operator
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]
MANUSCRIPT = Path(__file__).resolve().parent / "manuscript.md"
DEFAULT_OUT = REPO / "paper" / "build"
DEFAULT_QUICK_OUT = DEFAULT_OUT / "quick"


class BuildError(Exception):
    """The paper cannot be built; the message says why (missing key, file, image)."""


@dataclass(frozen=True)
class Stage:
    """One analysis whose outputs the paper uses.

    Attributes
    ----------
    name : str
        Folder under ``OUT/outputs/``.
    namespace : str
        The first part of the placeholder keys into its main JSON.
    main : str
        Its main JSON file (``findings.json``, ...).
    command : str
        How to make the folder by hand (for messages).
    """

    name: str
    namespace: str
    main: str
    command: str


STAGES: tuple[Stage, ...] = (
    Stage("fig3_4", "fig3_4", "findings.json", "modfit reproduce fig3_4 --out DIR/fig3_4"),
    Stage("fig5_7", "fig5_7", "findings.json", "modfit reproduce fig5_7 --out DIR/fig5_7"),
    Stage("fig9_10", "fig9_10", "findings.json", "modfit reproduce fig9_10 --out DIR/fig9_10"),
    Stage("walkway_human", "walkway", "walkway_human.json",
          "python -m analyses.walkway_human --out DIR/walkway_human"),
    Stage("recovery", "recovery", "recovery.json",
          "python -m analyses.recovery_figures --out DIR/recovery"),
)
#: Sub-folders not copied by ``--from-outputs`` (resume caches, per-subject files).
SKIP_DIRS = {"runs", "subjects", "__pycache__"}
#: Files not copied by ``--from-outputs`` (large per-step tables the paper does not read).
SKIP_SUFFIXES = (".csv.gz", ".npz", ".tmp")


# -----------------------------------------------------------------------------
# stage 1: analyses
# -----------------------------------------------------------------------------
def _read_json(path: Path):
    # the figure scripts write NaN into findings.json; Python's json reads it
    return json.loads(path.read_text(encoding="utf-8"))


def _check_size(stage: Stage, folder: Path, quick: bool) -> bool:
    """True if ``folder`` holds a finished run of ``stage`` of this size; error if the other."""
    main = folder / stage.main
    if not main.exists():
        return False
    try:
        data = _read_json(main)
    except (json.JSONDecodeError, OSError):
        return False
    was = data.get("quick", data.get("settings", {}).get("quick"))
    if was is not None and bool(was) != bool(quick):
        size = "quick" if was else "full"
        raise BuildError(
            f"{folder} holds a {size} run of {stage.name}, but this build is "
            f"{'quick' if quick else 'full'}; build into another --out (defaults: "
            f"{DEFAULT_OUT} full, {DEFAULT_QUICK_OUT} quick)")
    return True


def run_stage(stage: Stage, folder: Path, *, quick: bool, seed: int, jobs: int,
              walkway_data: Path | None, rerun: bool) -> str:
    """Run (or resume, or reuse) one analysis into ``folder``; returns what happened."""
    existed = _check_size(stage, folder, quick)
    folder.mkdir(parents=True, exist_ok=True)
    if stage.name in ("fig3_4", "fig5_7", "fig9_10"):
        from analyses.figures import get_figure

        get_figure(stage.name)(folder, quick=quick, seed=seed, progress=False)
        return "resumed" if existed else "ran"
    if stage.name == "walkway_human":
        from analyses import walkway_human as wh

        saved = folder / "walkway_human.json"
        current = saved.exists() and json.loads(saved.read_text(encoding="utf-8")).get(
            "result_version") == wh.RESULT_VERSION
        if existed and current and not rerun:
            return "reused (finished run of this size; --rerun to run again)"
        from analyses.walkway_data import DataNotFound, resolve_data_dir

        try:
            data = resolve_data_dir(walkway_data)
        except DataNotFound as e:
            raise BuildError(f"{e} (--walkway-data DIR here), or build from computed outputs "
                             "with --from-outputs") from None
        command = ("python -m analyses.walkway_human --out " + str(folder)
                   + (" --quick" if quick else "") + f" --jobs {jobs}")
        wh.run(data, folder, quick=quick, jobs=jobs, seed=seed, command=command)
        return "ran"
    if stage.name == "recovery":
        from analyses import recovery_figures

        recovery_figures.make(folder, quick=quick, seed=seed, progress=False, workers=jobs)
        return "resumed" if existed else "ran"
    raise BuildError(f"unknown stage {stage.name}")


def copy_outputs(src: Path, dst: Path) -> int:
    """Copy every stage folder of ``src`` into ``dst`` (figures, tables, JSON); file count."""
    src, dst = Path(src).resolve(), Path(dst).resolve()
    if not src.is_dir():
        raise BuildError(f"--from-outputs {src}: no such folder")
    if src == dst:
        return 0
    n = 0
    for stage in STAGES:
        base = src / stage.name
        if not base.is_dir():
            continue  # reported by the check that follows
        for path in base.rglob("*"):
            rel = path.relative_to(base)
            if path.is_dir() or SKIP_DIRS & set(rel.parts) or path.name.endswith(SKIP_SUFFIXES):
                continue
            target = dst / stage.name / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, target)
            n += 1
    return n


def check_outputs(outputs: Path) -> None:
    """Every stage's main JSON exists in ``outputs``; else one error naming each missing file."""
    missing = [(s, outputs / s.name / s.main) for s in STAGES
               if not (outputs / s.name / s.main).exists()]
    if missing:
        lines = [f"  {p}  (made by: {s.command.replace('DIR', str(outputs))})" for s, p in missing]
        raise BuildError("missing output file(s):\n" + "\n".join(lines))


# -----------------------------------------------------------------------------
# stage 2: values and placeholders
# -----------------------------------------------------------------------------
class Values:
    """Looks up placeholder keys in the outputs' JSON and CSV files.

    Parameters
    ----------
    outputs : Path
        The ``OUT/outputs`` folder.
    extra : dict, optional
        More namespaces (``build``: the build's own settings).
    """

    def __init__(self, outputs: Path, extra: dict | None = None) -> None:
        self.outputs = Path(outputs)
        self.spaces: dict = {}
        self.sources: dict[str, Path] = {}
        for s in STAGES:
            path = self.outputs / s.name / s.main
            self.sources[s.namespace] = path
            self.spaces[s.namespace] = _read_json(path)
        for k, v in (extra or {}).items():
            self.spaces[k] = v
        self._csv: dict[Path, pd.DataFrame] = {}

    def lookup(self, key: str):
        """The value of ``key`` (JSON path or CSV cell)."""
        if ".csv[" in key:
            return self._csv_lookup(key)
        parts = key.split(".")
        if parts[0] not in self.spaces:
            raise KeyError(f"unknown namespace {parts[0]!r} (namespaces: "
                           f"{', '.join(self.spaces)})")
        where = str(self.sources.get(parts[0], parts[0]))
        return _walk(self.spaces[parts[0]], parts[1:], parts[0], where)

    def _csv_lookup(self, key: str):
        m = re.fullmatch(r"(?P<file>[^\[]+\.csv)\[(?P<sel>[^\]]*)\]\.(?P<col>.+)", key)
        if not m:
            raise KeyError(f"CSV key {key!r}: expected STAGE/FILE.csv[col=value,...].column")
        path = self.outputs / m["file"]
        if not path.exists():
            raise FileNotFoundError(f"missing output file {path}")
        if path not in self._csv:
            self._csv[path] = pd.read_csv(path, dtype=str, keep_default_na=False)
        df = self._csv[path]
        mask = pd.Series(True, index=df.index)
        for cond in filter(None, m["sel"].split(",")):
            col, _, val = cond.partition("=")
            if col not in df.columns:
                raise KeyError(f"{path.name} has no column {col!r} (columns: "
                               f"{', '.join(df.columns)})")
            mask &= df[col].map(lambda x, v=val: _same(x, v))
        if m["col"] not in df.columns:
            raise KeyError(f"{path.name} has no column {m['col']!r} (columns: "
                           f"{', '.join(df.columns)})")
        rows = df.loc[mask, m["col"]]
        if len(rows) != 1:
            raise KeyError(f"{path.name}[{m['sel']}] matches {len(rows)} rows, expected 1")
        return _parse_cell(rows.iloc[0])


def _same(cell: str, value: str) -> bool:
    if cell == value:
        return True
    try:
        return float(cell) == float(value)
    except ValueError:
        return False


def _parse_cell(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    try:
        v = float(text)
    except ValueError:
        return text
    return int(v) if re.fullmatch(r"-?\d+", text) else v


def _walk(obj, parts: list[str], done: str, where: str):
    if not parts:
        return obj
    if isinstance(obj, dict):
        # a key may hold dots ("beta0.1"): try the longest join first
        for n in range(len(parts), 0, -1):
            k = ".".join(parts[:n])
            if k in obj:
                return _walk(obj[k], parts[n:], f"{done}.{k}", where)
        keys = ", ".join(list(map(str, obj))[:25])
        raise KeyError(f"no key {parts[0]!r} under {done} in {where} (keys: {keys})")
    if isinstance(obj, list):
        try:
            return _walk(obj[int(parts[0])], parts[1:], f"{done}.{parts[0]}", where)
        except (ValueError, IndexError):
            raise KeyError(f"{done} in {where} is a list of {len(obj)}; "
                           f"{parts[0]!r} is not an index") from None
    raise KeyError(f"{done} in {where} is a value ({obj!r}), it has no {parts[0]!r}")


_FUNCS: dict[str, Callable] = {
    "abs": abs, "min": min, "max": max, "len": len, "round": round,
    "finite": lambda x: isinstance(x, (int, float)) and not isinstance(x, bool)
    and math.isfinite(x),
}
_OPS = {"+", "-", "*", "/", "(", ")", "<", ">", "<=", ">=", "==", "!=", "and", "or", "not",
        ","}
_BIN = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
        ast.Div: operator.truediv}
_CMP = {ast.Lt: operator.lt, ast.Gt: operator.gt, ast.LtE: operator.le, ast.GtE: operator.ge,
        ast.Eq: operator.eq, ast.NotEq: operator.ne}
_FORMAT = re.compile(r"[<>=^]?[+\- ]?#?0?\d*[,_]?(\.\d+)?[bcdeEfFgGnosxX%]?")


class Template:
    """Fills a manuscript's placeholders from :class:`Values`.

    After :meth:`fill`, ``records`` lists every ``{{ }}`` placeholder filled
    (expression, value, text) and ``errors`` every one that failed.
    """

    def __init__(self, values: Values) -> None:
        self.values = values
        self.records: list[dict] = []
        self.errors: list[str] = []

    # --- expressions
    def evaluate(self, expr: str):
        """The value of an expression (see the module docstring)."""
        expr = re.sub(r"\b(abs|min|max|len|round|finite)\(", r"\1 ( ", expr)
        tokens = expr.split()
        if not tokens:
            raise KeyError("empty placeholder")
        env, py = {}, []
        for i, tok in enumerate(tokens):
            nxt = tokens[i + 1] if i + 1 < len(tokens) else ""
            if tok in _OPS:
                py.append(tok)
            elif tok in _FUNCS and nxt == "(":
                py.append(tok)
            elif re.fullmatch(r"-?\d+(\.\d+)?([eE][-+]?\d+)?", tok):
                py.append(tok)
            else:
                name = f"_k{len(env)}"
                env[name] = self.values.lookup(tok)
                py.append(name)
        tree = ast.parse(" ".join(py), mode="eval")
        return self._eval(tree.body, env, expr)

    def _eval(self, node, env, expr):
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -self._num(self._eval(node.operand, env, expr), expr)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.Not):
            return not self._eval(node.operand, env, expr)
        if isinstance(node, ast.BinOp) and type(node.op) in _BIN:
            a = self._num(self._eval(node.left, env, expr), expr)
            b = self._num(self._eval(node.right, env, expr), expr)
            try:
                return _BIN[type(node.op)](a, b)
            except ZeroDivisionError:
                return math.nan
        if isinstance(node, ast.BoolOp):
            vals = [self._eval(v, env, expr) for v in node.values]
            return all(vals) if isinstance(node.op, ast.And) else any(vals)
        if isinstance(node, ast.Compare):
            left = self._eval(node.left, env, expr)
            for op, right_node in zip(node.ops, node.comparators, strict=True):
                right = self._eval(right_node, env, expr)
                if left is None or right is None:
                    raise ValueError(f"{expr!r}: compares a missing (null) value")
                if not _CMP[type(op)](left, right):
                    return False
                left = right
            return True
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in _FUNCS:
            return _FUNCS[node.func.id](*[self._eval(a, env, expr) for a in node.args])
        raise ValueError(f"{expr!r}: unsupported expression")

    @staticmethod
    def _num(v, expr):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ValueError(f"{expr!r}: {v!r} is not a number")
        return v

    # --- placeholders
    def value_text(self, body: str) -> str:
        """Text of one ``{{ body }}`` placeholder."""
        expr, fmt, fallback = body.strip(), "", None
        if "??" in expr:
            expr, _, fallback = expr.partition("??")
            expr, fallback = expr.strip(), fallback.strip()
        if ":" in expr:
            head, _, tail = expr.rpartition(":")
            if _FORMAT.fullmatch(tail.strip()):
                expr, fmt = head.strip(), tail.strip()
        value = self.evaluate(expr)
        if fallback is not None and (value is None or (
                isinstance(value, float) and not math.isfinite(value))):
            self.records.append({"placeholder": "{{" + body + "}}", "expression": expr,
                                 "format": fmt, "value": None, "text": fallback,
                                 "number": False, "fallback": True})
            return fallback
        if isinstance(value, bool):
            text = "yes" if value else "no"
        elif isinstance(value, (int, float)):
            if not math.isfinite(value):
                raise ValueError(f"{expr!r} is not a finite number ({value})")
            if fmt:
                text = format(value, fmt)
            else:
                text = str(value) if isinstance(value, int) else format(value, ".3g")
        elif value is None:
            raise ValueError(f"{expr!r} is null (not estimated in this run)")
        elif isinstance(value, str):
            text = format(value, fmt) if fmt else value
        else:
            raise ValueError(f"{expr!r} is a {type(value).__name__}, not a value")
        self.records.append({"placeholder": "{{" + body + "}}", "expression": expr,
                             "format": fmt, "value": value, "text": text,
                             "number": isinstance(value, (int, float))
                             and not isinstance(value, bool)})
        return text

    def choose(self, body: str) -> str:
        """Text of one ``[[ COND ? TEXT :: OTHER ]]`` choice."""
        if "?" not in body:
            raise ValueError(f"[[{body}]]: expected [[ COND ? TEXT :: OTHER ]]")
        cond, _, rest = body.partition("?")
        yes, _, no = rest.partition("::")
        value = self.evaluate(cond.strip())
        if value is None:
            raise ValueError(f"{cond.strip()!r} is null (not estimated in this run)")
        return (yes if value else no).strip()

    def fill(self, text: str) -> str:
        """``text`` with comments dropped, choices made and values filled."""
        text = re.sub(r"<!--.*?-->\n?", "", text, flags=re.S)
        choice = re.compile(r"( ?)\[\[((?:(?!\[\[).)*?)\]\]", re.S)

        def do_choice(m):
            try:
                text = self.choose(m.group(2))
                return m.group(1) + text if text else ""
            except (KeyError, ValueError, FileNotFoundError, TypeError) as e:
                self.errors.append(f"[[{_short(m.group(2))}]]: {_msg(e)}")
                return "??"

        while choice.search(text):
            text = choice.sub(do_choice, text)

        def do_value(m):
            try:
                return self.value_text(m.group(1))
            except (KeyError, ValueError, FileNotFoundError, TypeError) as e:
                self.errors.append(f"{{{{{m.group(1).strip()}}}}}: {_msg(e)}")
                return "??"

        return re.sub(r"\{\{(.*?)\}\}", do_value, text, flags=re.S)


def _short(s: str, n: int = 60) -> str:
    s = " ".join(s.split())
    return s if len(s) <= n else s[:n] + "..."


def _msg(e: Exception) -> str:
    return str(e.args[0]) if isinstance(e, KeyError) and e.args else str(e)


def fill_manuscript(template_text: str, outputs: Path, extra: dict | None = None):
    """Fill ``template_text`` from ``outputs``.

    Returns
    -------
    text : str
        The filled Markdown.
    records : list of dict
        Every value placeholder filled.

    Raises
    ------
    BuildError
        Listing every placeholder that could not be filled and every image
        that does not exist (image paths are relative to ``outputs.parent``).
    """
    tpl = Template(Values(outputs, extra))
    text = tpl.fill(template_text)
    errors = list(tpl.errors)
    left = re.findall(r"\{\{.*?\}\}|\[\[.*?\]\]", text, flags=re.S)
    errors += [f"unfilled placeholder {p}" for p in left]
    for src in image_paths(text):
        if not (outputs.parent / src).exists():
            errors.append(f"missing image {outputs.parent / src}")
    if errors:
        raise BuildError(f"{len(errors)} problem(s) filling the manuscript:\n  "
                         + "\n  ".join(errors))
    return text, tpl.records


def image_paths(text: str) -> list[str]:
    """Paths of the Markdown images ``![alt](path)`` in ``text``."""
    return re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text)


# -----------------------------------------------------------------------------
# stage 3: HTML
# -----------------------------------------------------------------------------
_CSS = """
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


def _inline(text: str, base: Path | None, embed: bool) -> str:
    """Inline Markdown (code, images, links, bold, italics) to HTML."""
    codes: list[str] = []

    def keep_code(m):
        codes.append(f"<code>{html.escape(m.group(1))}</code>")
        return f"\x00{len(codes) - 1}\x00"

    text = re.sub(r"`([^`]+)`", keep_code, text)
    text = html.escape(text, quote=False)
    text = re.sub(r"!\[([^\]]*)\]\(([^)\s]+)\)",
                  lambda m: _img(m.group(2), m.group(1), base, embed), text)
    text = re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r'<a href="\2">\1</a>', text)
    text = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", text)
    text = re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"<em>\1</em>", text)
    return re.sub(r"\x00(\d+)\x00", lambda m: codes[int(m.group(1))], text)


def _img(src: str, alt: str, base: Path | None, embed: bool) -> str:
    url = src
    if embed and base is not None and (base / src).exists():
        data = base64.b64encode((base / src).read_bytes()).decode("ascii")
        url = f"data:image/png;base64,{data}"
    return f'<img src="{url}" alt="{html.escape(alt)}">'


def _cells(line: str) -> list[str]:
    s = line.strip()
    if s.startswith("|"):
        s = s[1:]
    if s.endswith("|"):
        s = s[:-1]
    return [c.strip() for c in s.split("|")]


def markdown_to_html(text: str, base: Path | None = None, embed: bool = True,
                     title: str = "") -> str:
    """A small Markdown to HTML conversion: one self-contained page.

    Handles ATX headings, paragraphs, ``**bold**``, ``*italic*``, inline
    code, links, images (an image alone in a paragraph becomes a figure with
    its alt text as caption), unordered and ordered lists, pipe tables,
    fenced code blocks, block quotes and horizontal rules.

    Parameters
    ----------
    text : str
        Markdown.
    base : Path, optional
        Folder that image paths are relative to.
    embed : bool
        Embed images as ``data:`` URLs (the page is then one file).
    title : str
        The page title (default: the first heading).
    """
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    inl = lambda s: _inline(s, base, embed)  # noqa: E731
    if not title:
        title = next((ln.lstrip("#").strip() for ln in lines if ln.startswith("# ")), "paper")
    while i < len(lines):
        line = lines[i]
        s = line.strip()
        if not s:
            i += 1
            continue
        if s.startswith("```"):
            j = i + 1
            while j < len(lines) and not lines[j].strip().startswith("```"):
                j += 1
            out.append("<pre><code>" + html.escape("\n".join(lines[i + 1:j])) + "</code></pre>")
            i = j + 1
            continue
        m = re.match(r"(#{1,6})\s+(.*)", s)
        if m:
            level = len(m.group(1))
            anchor = re.sub(r"[^a-z0-9]+", "-", m.group(2).lower()).strip("-")
            out.append(f'<h{level} id="{anchor}">{inl(m.group(2))}</h{level}>')
            i += 1
            continue
        if re.fullmatch(r"(-{3,}|\*{3,})", s):
            out.append("<hr>")
            i += 1
            continue
        if s.startswith("|") and i + 1 < len(lines) and re.fullmatch(
                r"\|?\s*:?-{3,}:?\s*(\|\s*:?-{3,}:?\s*)*\|?", lines[i + 1].strip()):
            head = _cells(s)
            rows = []
            j = i + 2
            while j < len(lines) and lines[j].strip().startswith("|"):
                rows.append(_cells(lines[j]))
                j += 1
            t = ["<table>", "<thead><tr>" + "".join(f"<th>{inl(c)}</th>" for c in head)
                 + "</tr></thead>", "<tbody>"]
            t += ["<tr>" + "".join(f"<td>{inl(c)}</td>" for c in r) + "</tr>" for r in rows]
            t += ["</tbody>", "</table>"]
            out.append("\n".join(t))
            i = j
            continue
        if s.startswith(">"):
            j = i
            quote = []
            while j < len(lines) and lines[j].strip().startswith(">"):
                quote.append(lines[j].strip()[1:].strip())
                j += 1
            out.append("<blockquote>" + markdown_to_html("\n".join(quote), base, embed,
                                                         title="\x00body")
                       + "</blockquote>")
            i = j
            continue
        m = re.match(r"([-*]|\d+\.)\s+", s)
        if m:
            ordered = m.group(1)[0].isdigit()
            pat = r"\d+\.\s+" if ordered else r"[-*]\s+"
            items: list[str] = []
            j = i
            while j < len(lines) and lines[j].strip():
                ln = lines[j]
                if re.match(pat, ln.strip()) and not ln.startswith("  "):
                    items.append(re.sub("^" + pat, "", ln.strip()))
                elif items:
                    items[-1] += " " + ln.strip()
                j += 1
            tag = "ol" if ordered else "ul"
            out.append(f"<{tag}>" + "".join(f"<li>{inl(x)}</li>" for x in items) + f"</{tag}>")
            i = j
            continue
        para = []
        j = i
        while j < len(lines) and lines[j].strip() and not re.match(
                r"(#{1,6}\s|```|\||>|[-*]\s|\d+\.\s)", lines[j].strip()):
            para.append(lines[j].strip())
            j += 1
        if not para:  # a line no rule took: keep it as a paragraph
            para, j = [s], i + 1
        body = " ".join(para)
        im = re.fullmatch(r"!\[([^\]]*)\]\(([^)\s]+)\)", body)
        if im:
            out.append(f"<figure>{_img(im.group(2), im.group(1), base, embed)}"
                       f"<figcaption>{inl(im.group(1))}</figcaption></figure>")
        else:
            out.append(f"<p>{inl(body)}</p>")
        i = j
    body = "\n".join(out)
    if title == "\x00body":
        return body
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
            f"{body}\n</body>\n</html>\n")


# -----------------------------------------------------------------------------
# stage 4: PDF
# -----------------------------------------------------------------------------
PDF_TOOLS = ("pandoc", "wkhtmltopdf", "chromium", "chromium-browser", "google-chrome")


def write_pdf(html_path: Path, md_path: Path, pdf_path: Path) -> str:
    """Write ``pdf_path`` with the first tool found; returns what was done."""
    for tool in PDF_TOOLS:
        exe = shutil.which(tool)
        if not exe:
            continue
        if tool == "pandoc":
            cmd = [exe, str(md_path), "-o", str(pdf_path), "--resource-path", str(md_path.parent)]
        elif tool == "wkhtmltopdf":
            cmd = [exe, "--enable-local-file-access", str(html_path), str(pdf_path)]
        else:
            cmd = [exe, "--headless", "--disable-gpu", f"--print-to-pdf={pdf_path}",
                   html_path.resolve().as_uri()]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        if r.returncode == 0 and pdf_path.exists():
            return f"wrote {pdf_path} with {tool}"
        return f"{tool} failed ({r.returncode}): {r.stderr.strip()[:200]}; kept the HTML"
    return f"no PDF tool found ({', '.join(PDF_TOOLS)}): kept paper.html"


# -----------------------------------------------------------------------------
# the build
# -----------------------------------------------------------------------------
def build(out: Path | None = None, *, quick: bool = False, from_outputs: Path | None = None,
          seed: int = 0, jobs: int = 2, walkway_data: Path | None = None, rerun: bool = False,
          manuscript: Path = MANUSCRIPT, pdf: bool = True, log=None) -> dict:
    """Build the paper; returns the timings and paths (also in ``OUT/build.json``).

    Parameters
    ----------
    out : Path, optional
        Output folder (default ``paper/build``, quick: ``paper/build/quick``).
    quick : bool
        Quick analyses (small runs; the numbers are not the paper's).
    from_outputs : Path, optional
        Build from computed outputs (``DIR/<stage>/``); runs no analysis.
    seed : int
        Root seed of every analysis.
    jobs : int
        Worker processes for the analyses that use them.
    walkway_data : Path, optional
        The walkway VR folder (default: ``$MODFIT_WALKWAY_DATA``).
    rerun : bool
        Run the walkway analysis again even if a finished run exists.
    manuscript : Path
        The template.
    pdf : bool
        Try to write a PDF.
    log : callable
        Where progress lines go.

    Raises
    ------
    BuildError
        A missing output file, placeholder key or image, or a non-finite number.
    """
    if log is None:
        def log(msg):
            print(msg, flush=True)
    out = Path(out or (DEFAULT_QUICK_OUT if quick else DEFAULT_OUT)).resolve()
    outputs = out / "outputs"
    outputs.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    status: dict[str, str] = {}
    t_all = time.perf_counter()
    if from_outputs is not None:
        t = time.perf_counter()
        n = copy_outputs(Path(from_outputs), outputs)
        timings["copy"] = time.perf_counter() - t
        log(f"[paper] copy outputs from {from_outputs}: {n} files in {timings['copy']:.1f} s")
    else:
        for stage in STAGES:
            t = time.perf_counter()
            log(f"[paper] {stage.name}: running ({'quick' if quick else 'full'}) ...")
            status[stage.name] = run_stage(stage, outputs / stage.name, quick=quick, seed=seed,
                                           jobs=jobs, walkway_data=walkway_data, rerun=rerun)
            timings[stage.name] = time.perf_counter() - t
            log(f"[paper] {stage.name}: {status[stage.name]} in {timings[stage.name]:.1f} s")
    check_outputs(outputs)

    t = time.perf_counter()
    if not Path(manuscript).exists():
        raise BuildError(f"missing manuscript {manuscript}")
    sizes = {s.name: bool(_read_json(outputs / s.name / s.main).get(
        "quick", _read_json(outputs / s.name / s.main).get("settings", {}).get("quick")))
        for s in STAGES}
    extra = {"build": {"quick": any(sizes.values()), "sizes": sizes}}
    text, records = fill_manuscript(Path(manuscript).read_text(encoding="utf-8"), outputs, extra)
    (out / "paper.md").write_text(text, encoding="utf-8")
    (out / "values.json").write_text(json.dumps(records, indent=1, default=str) + "\n",
                                     encoding="utf-8")
    timings["fill"] = time.perf_counter() - t
    log(f"[paper] fill: {len(records)} values into {out / 'paper.md'} in {timings['fill']:.2f} s")

    t = time.perf_counter()
    (out / "paper.html").write_text(markdown_to_html(text, base=out), encoding="utf-8")
    timings["html"] = time.perf_counter() - t
    log(f"[paper] html: {out / 'paper.html'} in {timings['html']:.2f} s")

    pdf_msg = "skipped (--no-pdf)"
    if pdf:
        t = time.perf_counter()
        pdf_msg = write_pdf(out / "paper.html", out / "paper.md", out / "paper.pdf")
        timings["pdf"] = time.perf_counter() - t
    log(f"[paper] pdf: {pdf_msg}")
    timings["total"] = time.perf_counter() - t_all
    log(f"[paper] total {timings['total']:.1f} s")
    result = {"out": str(out), "quick": quick, "from_outputs": None if from_outputs is None
              else str(from_outputs), "sizes": sizes, "status": status,
              "timings_s": {k: round(v, 2) for k, v in timings.items()}, "pdf": pdf_msg,
              "n_values": len(records)}
    (out / "build.json").write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    return result


def main(argv: list[str] | None = None) -> int:
    """Command line entry point."""
    ap = argparse.ArgumentParser(prog="python -m paper.build",
                                 description="Build the paper from the analyses' outputs.")
    ap.add_argument("--quick", action="store_true",
                    help="quick analyses (tests; the numbers are not the paper's)")
    ap.add_argument("--out", type=Path, default=None,
                    help=f"output folder (default {DEFAULT_OUT.relative_to(REPO)}; "
                         f"quick: {DEFAULT_QUICK_OUT.relative_to(REPO)})")
    ap.add_argument("--from-outputs", type=Path, default=None, metavar="DIR",
                    help="build from computed outputs DIR/<stage>/ (runs no analysis)")
    ap.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--walkway-data", type=Path, default=None, help="walkway VR data folder")
    ap.add_argument("--rerun", action="store_true",
                    help="run the walkway analysis again even if finished")
    ap.add_argument("--no-pdf", action="store_true", help="do not try to write a PDF")
    a = ap.parse_args(argv)
    try:
        build(a.out, quick=a.quick, from_outputs=a.from_outputs, seed=a.seed, jobs=a.jobs,
              walkway_data=a.walkway_data, rerun=a.rerun, pdf=not a.no_pdf)
    except BuildError as e:
        print(f"paper.build: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
