"""How an info_ column read from a file is typed (modfit.formats.info_columns)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from modfit.formats.frames import normalise_info
from modfit.formats.info_columns import infer_json, infer_text


@pytest.mark.parametrize(
    ("cells", "kind", "dtype"),
    [
        (["1", "-2", "+3"], "i", "int64"),
        (["1", None, "3"], "masked", "Int64"),
        (["1", "2.5", None], "f", "float64"),
        (["1e3", "inf"], "f", "float64"),
        (["1", "x"], "O", "str"),
        (["1", "nan"], "O", "str"),  # as pandas reads it: "nan" is text
        (["1", "1_0"], "O", "str"),  # float() would read 10
        (["\u0661", "2"], "O", "str"),  # float() would read the Arabic-Indic 1
        ([None, None], "f", "float64"),
        (["9" * 30, "1"], "f", "float64"),  # past int64: a float column, as pandas makes it
    ],
)
def test_text_cells_are_typed(cells, kind, dtype):
    typed = infer_text(cells)
    if kind == "masked":
        assert isinstance(typed, np.ma.MaskedArray) and typed.mask.tolist() == [False, True, False]
    else:
        assert not isinstance(typed, np.ma.MaskedArray) and typed.dtype.kind == kind
    assert str(normalise_info(typed).dtype) == dtype


def test_json_values_are_typed():
    assert infer_json([1, 2]).dtype == np.int64
    gap = infer_json([1, None])
    assert isinstance(gap, np.ma.MaskedArray) and str(normalise_info(gap).dtype) == "Int64"
    assert infer_json([1, 2.5, None]).dtype == np.float64
    assert str(normalise_info(infer_json(["a", None])).dtype) == "str"
    mixed = infer_json([True, "a", 1])
    assert mixed.dtype == object and mixed.tolist() == [True, "a", 1]


def _cell_by_cell(cells):
    """infer_text's rule read one cell at a time (the whole-column reading must agree)."""
    import re

    from modfit.formats.info_columns import _floats, _ints
    from modfit.formats.validate import text_number

    present = [c for c in cells if c is not None]
    if not present:
        return np.full(len(cells), np.nan)
    if all(re.match(r"^[+-]?[0-9]+$", c) for c in present):
        ints = _ints([None if c is None else int(c) for c in cells])
        if ints is not None:
            return ints
    numbers = [None if c is None else text_number(c) for c in cells]
    if any(v is None for v, c in zip(numbers, cells, strict=True) if c is not None):
        return np.array(cells, dtype=object)
    return _floats(numbers)


CELLS = ["0", "-0", "+7", "007", "12", "1.5", "-2.25e3", "1e400", "inf", "-Infinity", "nan",
         "1_0", " 3", "4 ", "x", "", "\u0661", "9223372036854775807", "9223372036854775808",
         "3\n", "0.1", None]


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(CELLS), min_size=1, max_size=8))
def test_the_whole_column_reading_agrees_with_the_cell_by_cell_rule(cells):
    got, want = infer_text(cells), _cell_by_cell(cells)
    assert type(got) is type(want) and got.dtype == want.dtype
    if isinstance(want, np.ma.MaskedArray):
        assert got.mask.tolist() == want.mask.tolist()
        assert got.filled(0).tolist() == want.filled(0).tolist()
    elif want.dtype == object:
        assert got.tolist() == want.tolist()
    else:
        np.testing.assert_array_equal(got, want)
        assert np.signbit(got).tolist() == np.signbit(want).tolist()
