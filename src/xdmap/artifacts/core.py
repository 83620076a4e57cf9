"""The machinery of typed result files: a Parquet table (:class:`TableArtifact`) and a JSON record
(:class:`RecordArtifact`) that record what they are and whose they are, check it on read, and
raise :class:`ArtifactError` naming the file, the field, what was expected and what was found."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from xdmap import io

_META = b"xdmap"


class ArtifactError(ValueError):
    """A result file is missing, corrupt, of another kind, or breaks its schema."""

    def __init__(self, path: str | Path, field: str, expected: str, found: str | None = None):
        self.path, self.field, self.expected, self.found = str(path), field, expected, found
        super().__init__(f"{path}: field '{field}': expected {expected}" + (f", found {found}" if found is not None else ""))


def regular_file(path: str | Path, expected: str) -> Path:
    """``path`` if it is a regular file, else an ArtifactError saying what stands there. A folder
    left where a file belongs would otherwise be read as something else (Parquet reads a folder
    as a dataset) or make Snakemake take the output as made."""
    path = Path(path)
    if path.is_file():
        return path
    found = "a directory" if path.is_dir() else "no such file" if not path.exists() else "not a regular file"
    raise ArtifactError(path, "file", expected, found)


def check_keys(path, kind: str, keys: tuple[str, ...], found: dict, expect: dict) -> dict[str, str]:
    if found.get("artifact") != kind:
        raise ArtifactError(path, "artifact", f"a {kind} artifact", repr(found.get("artifact", "no xdmap record")))
    for key in keys:
        if not isinstance(found.get(key), str):
            raise ArtifactError(path, key, "the artifact's identity", repr(found.get(key)))
    for key, value in expect.items():
        if found.get(key) != value:
            raise ArtifactError(path, key, repr(value), repr(found.get(key)))
    return {key: found[key] for key in keys}


def _identity(path, kind: str, keys: tuple[str, ...], given: dict) -> dict:
    if set(given) != set(keys) or not all(isinstance(v, str) and v for v in given.values()):
        raise ArtifactError(path, "identity", f"{kind} keyed by {', '.join(keys)} (non-empty strings)", repr(given))
    return {"artifact": kind, **{k: given[k] for k in keys}}


# ---------------------------------------------------------------------------------- Parquet tables

_PANDAS = {pa.int64(): "int64", pa.int32(): "int32", pa.uint8(): "uint8", pa.uint32(): "uint32",
           pa.float32(): "float32", pa.float64(): "float64", pa.bool_(): "bool", pa.string(): "string"}


@dataclass(frozen=True)
class TableArtifact:
    """A Parquet table: columns (name, Arrow type) in order, identified by ``keys``."""

    kind: str
    columns: tuple[tuple[str, pa.DataType], ...]
    keys: tuple[str, ...] = ("sequence",)
    doc: str = ""
    values: Callable[[pd.DataFrame, Any], None] | None = None  # value rules, checked on save and on read

    @property
    def names(self) -> list[str]:
        return [name for name, _ in self.columns]

    @property
    def schema(self) -> pa.Schema:
        return pa.schema(list(self.columns))

    def conform(self, table: pd.DataFrame) -> pd.DataFrame:
        """The table's columns in schema order with their pandas dtypes (lists stay objects)."""
        out = table[self.names].copy()
        return out.astype({n: _PANDAS[t] for n, t in self.columns if t in _PANDAS})

    def empty(self) -> pd.DataFrame:
        return self.conform(pd.DataFrame({n: pd.Series([], dtype=object) for n in self.names}))

    def save(self, path: str | Path, table: pd.DataFrame, **keys: str) -> None:
        """Write ``table`` atomically, checked against the schema, with its identity."""
        identity = _identity(path, self.kind, self.keys, keys)
        missing = [n for n in self.names if n not in table.columns]
        extra = [c for c in table.columns if c not in self.names]
        if missing or extra:
            raise ArtifactError(path, (missing or extra)[0], f"the {self.kind} columns {self.names}",
                                f"missing {missing}, unexpected {extra}")
        for key in self.keys:
            if key in self.names and not (table[key] == keys[key]).all():
                raise ArtifactError(path, key, f"'{keys[key]}' in every row (the artifact's {key})",
                                    repr(sorted(set(table[key].astype(str)))[:5]))
        if self.values is not None:
            self.values(table, path)
        try:
            arrow = pa.Table.from_pandas(table[self.names], schema=self.schema, preserve_index=False)
        except (pa.ArrowException, TypeError, ValueError) as err:
            raise ArtifactError(path, "columns", f"values of the types {self.schema}", str(err)) from err
        arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}),
                                               _META: json.dumps(identity, sort_keys=True).encode()})
        with io.atomic_path(path) as tmp:
            pq.write_table(arrow, tmp, write_page_checksum=True)  # CRC-32 per page, verified on read

    def identity(self, path: str | Path, **expect: str) -> dict[str, str]:
        """The keys a file records (its kind and any ``expect``-ed key values checked)."""
        regular_file(path, f"a {self.kind} table (.parquet)")
        try:
            schema = pq.read_schema(path)
        except (pa.ArrowException, OSError) as err:
            raise ArtifactError(path, "file", f"a Parquet {self.kind} table", str(err)) from err
        return check_keys(path, self.kind, self.keys, _parquet_record(schema, path), expect)

    def load(self, path: str | Path, **expect: str) -> pd.DataFrame:
        """The table, checked: its kind, ``expect``-ed keys, every column and its type."""
        return self.load_keyed(path, **expect)[1]

    def load_keyed(self, path: str | Path, **expect: str) -> tuple[dict[str, str], pd.DataFrame]:
        """(the keys the file records, the table), checked as :meth:`load`."""
        regular_file(path, f"a {self.kind} table (.parquet)")
        try:
            arrow = pq.read_table(path, page_checksum_verification=True)
        except (pa.ArrowException, OSError) as err:  # a page whose CRC does not match: a flipped bit
            raise ArtifactError(path, "file", f"a Parquet {self.kind} table (every page's checksum intact)",
                                str(err)) from err
        keys = check_keys(path, self.kind, self.keys, _parquet_record(arrow.schema, path), expect)
        for name, typ in self.columns:
            if name not in arrow.schema.names:
                raise ArtifactError(path, name, f"a column of type {typ}", "no such column")
            if arrow.schema.field(name).type != typ:
                raise ArtifactError(path, name, f"type {typ}", str(arrow.schema.field(name).type))
        extra = [n for n in arrow.schema.names if n not in self.names]
        if extra:
            raise ArtifactError(path, extra[0], f"only the {self.kind} columns {self.names}", "an unexpected column")
        table = self.conform(arrow.to_pandas())
        if self.values is not None:
            self.values(table, path)
        return keys, table


def first_bad(path, table: pd.DataFrame, bad: np.ndarray, field: str, expected: str, label: str = "") -> None:
    """An ArtifactError naming the first row where ``bad`` holds (and its ``label`` column's value)."""
    rows = np.flatnonzero(bad)
    if rows.size:
        i = int(rows[0])
        value = table[field].iat[i]
        value = value.item() if isinstance(value, np.generic) else value
        where = f"row {i}" + (f" ({label} {table[label].iat[i]})" if label else "")
        raise ArtifactError(path, field, expected, f"{rows.size} of {len(table)} rows, the first {where}: {value!r}")


def _parquet_record(schema: pa.Schema, path) -> dict:
    raw = (schema.metadata or {}).get(_META)
    try:
        return json.loads(raw) if raw else {}
    except json.JSONDecodeError as err:
        raise ArtifactError(path, "artifact", "a JSON xdmap record in the Parquet metadata", str(err)) from err


def by_key(items: Iterable[tuple[str, Any]], key: str = "sequence") -> dict[str, Any]:
    """{value: item} from (value of ``key``, item) pairs, in their order; a value twice is an error."""
    out: dict[str, Any] = {}
    for value, item in items:
        if value in out:
            raise ArtifactError(value, key, f"each {key} once among the inputs", "twice")
        out[value] = item
    return out


def by_sequence(tables: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    """{sequence: item} from (sequence, item) pairs, in their order; a sequence twice is an error."""
    return by_key(tables, "sequence")


def load_tables(artifact: TableArtifact, paths: Iterable[str | Path], key: str = "sequence",
                **expect: str) -> dict[str, pd.DataFrame]:
    """{value of ``key``: table} of several files of one artifact, keyed by what each records."""
    return by_key(((keys[key], table) for keys, table in (artifact.load_keyed(p, **expect) for p in paths)), key)


# ------------------------------------------------------------------------------------- JSON records

@dataclass(frozen=True)
class RecordArtifact:
    """A JSON record: required fields, identified by ``keys``."""

    kind: str
    fields: tuple[str, ...]
    keys: tuple[str, ...] = ("sequence",)

    def save(self, path: str | Path, record: dict, **keys: str) -> None:
        missing = [f for f in self.fields if f not in record]
        if missing:
            raise ArtifactError(path, missing[0], f"the {self.kind} fields {list(self.fields)}", "missing")
        data = {**_identity(path, self.kind, self.keys, keys), **record}
        with io.atomic_path(path) as tmp:
            tmp.write_text(json.dumps(data, indent=1, sort_keys=True, allow_nan=True) + "\n")

    def load(self, path: str | Path, **expect: str) -> dict:
        """The record without its identity fields (see :meth:`load_keyed`)."""
        return self.load_keyed(path, **expect)[1]

    def load_keyed(self, path: str | Path, **expect: str) -> tuple[dict[str, str], dict]:
        """(the keys the file records, the record without them)."""
        data = self._read(path)
        keys = check_keys(path, self.kind, self.keys, data, expect)
        missing = [f for f in self.fields if f not in data]
        if missing:
            raise ArtifactError(path, missing[0], f"the {self.kind} fields {list(self.fields)}", "missing")
        return keys, {k: v for k, v in data.items() if k not in ("artifact", *self.keys)}

    def _read(self, path) -> dict:
        regular_file(path, f"a {self.kind} record (.json)")
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ArtifactError(path, "file", f"a JSON {self.kind} record", str(err)) from err
        if not isinstance(data, dict):
            raise ArtifactError(path, "file", "a JSON object", type(data).__name__)
        return data


def load_records(artifact: RecordArtifact, paths: Iterable[str | Path]) -> dict[str, dict]:
    """{sequence: record} of several files of one record artifact, keyed by the sequence each records."""
    return by_sequence((keys["sequence"], record) for keys, record in map(artifact.load_keyed, paths))

