"""Fill the manuscript template (Jinja2) from the analyses' outputs.

The template is Jinja2 with :class:`jinja2.StrictUndefined`: a name that does
not exist is an error, and so is a key missing from an output (collected by
:class:`~paper.values.Values`, so one build names every problem). In the
template:

- ``{{ fig3_4.variance_over_best_fixed | f(".3f") }}``: a value in Python's
  format mini-language; ``{{ x }}`` alone writes an integer as it is and any
  other number with 3 significant digits;
- ``{{ x | f(".2f", na="NA") }}``: ``NA`` where ``x`` is null or not finite
  (a correlation a tiny study cannot estimate), recorded as a fallback;
- keys with dots or dashes as subscripts (``per_condition["beta0.01"]``), list
  items by index (``settings.betas[3]``), one CSV cell with
  ``cell("fig3_4/summary.csv", "column", condition="beta0.1")``;
- ``{% if ... %} ... {% else %} ... {% endif %}``: a sentence chosen by what
  the data show; ``len``, ``abs``, ``min``, ``max``, ``round`` and
  ``finite(x)`` are available.

Every value written is recorded (key, value, format, text) for ``values.json``.
A null or non-finite number without ``na=`` is an error.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import jinja2

from paper.values import Missing, Number, Values, is_finite_number

__all__ = ["FillError", "fill", "image_paths"]


class FillError(Exception):
    """The template could not be filled; the message lists every problem."""


class _Written(str):
    """Text already formatted by the ``f`` filter (``finalize`` leaves it alone)."""


class _Filler:
    def __init__(self, values: Values) -> None:
        self.values = values
        self.records: list[dict] = []

    def format(self, value: Any, fmt: str = "", na: str | None = None) -> str:
        if isinstance(value, Missing):
            return _Written("??")
        key = getattr(value, "key", None)
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if value is None or (number and not math.isfinite(value)):
            if na is not None:
                self.records.append({"key": key, "format": fmt, "value": None, "text": na,
                                     "number": False, "fallback": True})
                return _Written(na)
            what = key or "a computed value"
            self.values.errors.append(
                f"{what} is {'null (not estimated in this run)' if value is None else value}"
                + " (write | f(..., na=\"TEXT\") where that can happen)")
            return _Written("??")
        if isinstance(value, bool):
            text = "yes" if value else "no"
        elif number:
            if fmt:
                text = format(value, fmt)
            elif isinstance(value, Number):
                text = str(value)
            else:
                text = str(value) if isinstance(value, int) else format(value, ".3g")
        elif isinstance(value, str):
            text = format(value, fmt) if fmt else value
        else:
            self.values.errors.append(f"{key or value!r} is a {type(value).__name__}, "
                                      "not a value to write")
            return _Written("??")
        self.records.append({"key": key, "format": fmt, "value": value, "text": text,
                             "number": number})
        return _Written(text)

    def finalize(self, value: Any) -> Any:
        if isinstance(value, _Written | Missing) or (
                isinstance(value, str) and not isinstance(value, Number)):
            return value
        return self.format(value)


def fill(template_text: str, values: Values, *, name: str = "manuscript") -> tuple[str, list]:
    """The filled text and the record of every value written.

    Raises
    ------
    FillError
        Listing every missing key, null or non-finite number, unknown name and
        template syntax error.
    """
    filler = _Filler(values)
    env = jinja2.Environment(
        undefined=jinja2.StrictUndefined, autoescape=False, keep_trailing_newline=True,
        finalize=filler.finalize,
    )
    env.filters["f"] = filler.format
    env.globals.update(len=len, abs=abs, min=min, max=max, round=round,
                       finite=is_finite_number, cell=values.cell, **values.namespaces)
    try:
        text = env.from_string(template_text).render()
    except jinja2.TemplateSyntaxError as e:
        raise FillError(f"{name} line {e.lineno}: {e.message}") from None
    except jinja2.UndefinedError as e:
        raise FillError(f"{name}: {e.message} (namespaces: "
                        f"{', '.join(values.namespaces)})") from None
    except TypeError as e:  # e.g. a comparison with a null value
        raise FillError(f"{name}: {e} (a value compared or computed is null?)") from None
    errors = list(dict.fromkeys(values.errors))
    if errors:
        raise FillError(f"{len(errors)} problem(s) filling the {name}:\n  "
                        + "\n  ".join(errors))
    return text, filler.records


def image_paths(text: str) -> list[str]:
    """Paths of the Markdown images ``![alt](path)`` in ``text``."""
    return re.findall(r"!\[[^\]]*\]\(([^)\s]+)\)", text)


def missing_images(text: str, base: Path) -> list[str]:
    """Images of ``text`` that do not exist under ``base``."""
    return [f"missing image {base / src}" for src in image_paths(text)
            if not (base / src).exists()]
