"""The numbers the README prints, read back so that tests and benchmark checks compare the code
with the very digits a reader sees (not with a copy typed into the test).

A claim is held "to its printed digits": the measured value must round to what the README
prints, i.e. lie within half a unit of the last printed digit (:func:`printed_tolerance`).
"""

from __future__ import annotations

import re

from . import project_root

__all__ = ["readme_text", "table_rows", "row_with", "numbers", "printed_tolerance", "assert_printed"]

_NUMBER = re.compile(r"[+\-\u2212]?\d[\d,]*(?:\.\d+)?")


def readme_text() -> str:
    """The checkout's README.md."""
    return (project_root() / "README.md").read_text(encoding="utf-8")


def table_rows(heading: str) -> list[dict]:
    """The rows of the first Markdown table after the ``## heading`` line, as ``{column: cell}``."""
    lines = readme_text().splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == f"## {heading}")
    except StopIteration:
        raise AssertionError(f"README.md has no section '## {heading}'") from None
    table, seen = [], False
    for ln in lines[start + 1:]:
        if ln.startswith("## "):
            break
        if ln.startswith("|"):
            table.append(ln)
            seen = True
        elif seen:
            break
    if len(table) < 3:
        raise AssertionError(f"README.md section '## {heading}' has no table")
    cells = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in table]
    head = cells[0]
    return [dict(zip(head, r)) for r in cells[2:]]


def row_with(heading: str, text: str) -> dict:
    """The one row of :func:`table_rows` whose first cell contains ``text``."""
    rows = [r for r in table_rows(heading) if text in next(iter(r.values()))]
    if len(rows) != 1:
        raise AssertionError(f"README.md '## {heading}': {len(rows)} rows whose first cell contains {text!r}")
    return rows[0]


def numbers(text: str) -> list[str]:
    """The numbers in ``text`` as printed (``"16,869"``, ``"+264.9"``, ``"−3.0"``), in order."""
    return _NUMBER.findall(text)


def _value(token: str) -> float:
    return float(token.replace(",", "").replace("\u2212", "-"))


def printed_tolerance(token: str) -> float:
    """Half a unit of the last printed digit of ``token`` (``"86.63"`` -> 0.005; ``"16,869"`` -> 0.5)."""
    decimals = len(token.split(".")[1]) if "." in token else 0
    return 0.5 * 10.0 ** -decimals


def assert_printed(measured: float, token: str, what: str, *, exact: bool = False) -> None:
    """Fail unless ``measured`` rounds to the README's ``token`` (``exact``: equal, for counts).

    A relative 1e-9 of slack keeps a value that sits on a rounding boundary from failing on
    floating-point noise alone.
    """
    want = _value(token)
    if exact:
        assert measured == want, f"README prints {what} {token}; the code gives {measured}"
        return
    tol = printed_tolerance(token) * (1 + 1e-9)
    decimals = len(token.split(".")[1]) if "." in token else 0
    assert abs(measured - want) <= tol, (
        f"README prints {what} {token}; the code gives {measured:.{decimals + 3}f} "
        f"(prints as {measured:.{decimals}f}): correct the README or the code")
