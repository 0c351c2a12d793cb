"""Comparing nested results (JSON documents, dicts of statistics) with a stated tolerance on the
numbers and exact equality on everything else."""

import math


def assert_nested_close(got, want, *, rel=1e-12, abs_=1e-15, path="$"):
    """``got`` equals ``want`` key by key and item by item; floats to ``rel`` / ``abs_``, NaN equal
    to NaN, ints, strings, bools and None exactly. Two computations of the same number (another
    process, another executor) agree to rounding, not necessarily to the last bit."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and list(got) == list(want), f"{path}: keys {list(got)} != {list(want)}"
        for k in want:
            assert_nested_close(got[k], want[k], rel=rel, abs_=abs_, path=f"{path}.{k}")
    elif isinstance(want, (list, tuple)):
        assert isinstance(got, (list, tuple)) and len(got) == len(want), f"{path}: {got!r} != {want!r}"
        for i, (g, w) in enumerate(zip(got, want)):
            assert_nested_close(g, w, rel=rel, abs_=abs_, path=f"{path}[{i}]")
    elif isinstance(want, float) and not isinstance(got, bool) and isinstance(got, (int, float)):
        if math.isnan(want):
            assert math.isnan(got), f"{path}: {got!r} is not NaN"
        else:
            assert math.isclose(got, want, rel_tol=rel, abs_tol=abs_), f"{path}: {got!r} != {want!r} (rel {rel})"
    else:
        assert type(got) is type(want) and got == want, f"{path}: {got!r} != {want!r}"
