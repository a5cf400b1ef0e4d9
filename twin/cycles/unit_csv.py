"""The one reader of unit-header CSV files: cycle traces (`twin.cycles.traces`) and measured runs
(`twin.lab.measured`) both read their files with it.

The format both share: one header row whose names carry their units (case-insensitive, a UTF-8 byte-order
mark and blanks around a name ignored), then one row per sample; blank lines and lines whose first cell
starts with ``#`` are skipped. What the columns mean is the caller's; this module gives the header, the
data rows with their line numbers, and the checks every such file gets (no duplicate column, every row
as long as the header, readable UTF-8, well-formed CSV), each as one `TwinInputError` line that starts
with `where` (the file, as the caller names it).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from twin.errors import TwinInputError


@dataclass(frozen=True)
class UnitTable:
    """A unit-header CSV file as read: the header (lower case, renamed) and the data rows.

    Attributes:
        header: column names, lower case, after any renaming.
        header_line: the header's line number in the file (1-based).
        rows: (line number, cells) of every data row, each as long as the header.
    """

    header: list[str]
    header_line: int
    rows: list[tuple[int, list[str]]]


def read_unit_table(lines: Iterable[str], where: str, rename: Mapping[str, str] | None = None,
                    rename_source: str = "the channel map", max_rows: int | None = None) -> UnitTable:
    """Read the header and the data rows of a unit-header CSV file (see the module docstring).

    Args:
        lines: the file's lines (an open text file will do).
        where: the prefix of every error message, e.g. "cycle file 'x.csv'".
        rename: lower-case column name -> the name to use instead (applied before the duplicate check);
            every name it maps must be in the header.
        rename_source: who gave `rename`, for the error messages (e.g. "the sidecar").
        max_rows: refuse a file with more data rows than this, before reading the rest of it.

    Raises:
        TwinInputError: an empty file, a duplicate column, a row with another number of fields than
            the header, more than `max_rows` rows, malformed CSV or text that is not UTF-8.
    """
    reader = csv.reader(lines)
    header: list[str] | None = None
    header_line = 0
    rows: list[tuple[int, list[str]]] = []
    try:
        for row in reader:
            line_no = reader.line_num
            if not row or all(not cell.strip() for cell in row) or row[0].lstrip("\ufeff \t").startswith("#"):
                continue
            if header is None:
                header = [cell.strip().lstrip("\ufeff").lower() for cell in row]
                header_line = line_no
                if rename:
                    missing = sorted(k for k in rename if k not in header)
                    if missing:
                        raise TwinInputError(f"{where}: {rename_source} maps column(s) {', '.join(missing)} that "
                                             f"the file does not have")
                    header = [rename.get(h, h) for h in header]
                dupes = sorted({h for h in header if h and header.count(h) > 1})
                if dupes:
                    after = f" (after {rename_source}'s column names)" if rename else ""
                    raise TwinInputError(f"{where}: duplicate column(s) in header: {', '.join(dupes)}{after}")
                continue
            if len(row) != len(header):
                raise TwinInputError(f"{where}: line {line_no} has {len(row)} fields but the header "
                                     f"(line {header_line}) has {len(header)}")
            if max_rows is not None and len(rows) >= max_rows:  # stop at the limit, before the rest is read
                raise TwinInputError(f"{where}: more than {max_rows} samples (the limit)")
            rows.append((line_no, row))
    except csv.Error as exc:
        raise TwinInputError(f"{where}: malformed CSV at line {reader.line_num}: {exc}") from None
    except UnicodeDecodeError as exc:
        raise TwinInputError(f"{where}: cannot read the file as UTF-8 text ({exc.reason})") from None
    if header is None:
        raise TwinInputError(f"{where}: file is empty (no header row, no data rows)")
    return UnitTable(header, header_line, rows)


def parse_number(cell: str, column: str, line_no: int, where: str, missing_ok: bool = False) -> float:
    """One numeric cell; an infinity or text is an error, and so are a blank and NaN unless `missing_ok`
    (then a blank, 'nan', 'na' or 'null' is NaN: a dropout)."""
    text = cell.strip()
    if missing_ok and (text == "" or text.lower() in ("nan", "na", "null")):
        return math.nan
    if not text:
        raise TwinInputError(f"{where}: column '{column}' has an empty value at line {line_no}")
    try:
        value = float(text)
    except ValueError:
        raise TwinInputError(f"{where}: column '{column}' has a non-numeric value {text!r} at line {line_no}") from None
    if math.isnan(value):
        raise TwinInputError(f"{where}: column '{column}' has a NaN at line {line_no}")
    if math.isinf(value):
        raise TwinInputError(f"{where}: column '{column}' has an infinite value at line {line_no}")
    return value


def pick_column(header: list[str], accepted: Iterable[str], kind: str, where: str) -> str | None:
    """The one accepted column present in `header` (None if absent); two of them is an error."""
    present = [name for name in accepted if name in header]
    if len(present) > 1:
        raise TwinInputError(f"{where}: more than one {kind} column ({', '.join(present)}); keep one")
    return present[0] if present else None
