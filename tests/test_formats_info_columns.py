"""How an info_ column read from a file is typed (modfit.formats.info_columns)."""

from __future__ import annotations

import numpy as np
import pytest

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
