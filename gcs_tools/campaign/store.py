"""A campaign's directory: its SPEC, and its runs as Parquet written while they finish.

    DIR/campaign.json   name, digest of the SPEC and its scenario, number of samples
    DIR/spec.toml       the SPEC as given (replay reads it), DIR/scenario.toml its base scenario
    DIR/runs/part-*.parquet   the rows (gcs_tools.campaign.sample_flight.ROW_FIELDS + p_<parameter>)

Rows are flushed every FLUSH_S seconds or FLUSH_ROWS rows, each part written to a temporary
name and renamed, so a campaign killed at any moment leaves only whole files. Reading keeps
the first row of each sample: a sample is in the results exactly once, even if a worker died
after flying it and Dask flew it again, or the campaign was killed between a flush and its
end. ``pyarrow.parquet.read_table(DIR / "runs")`` reads them all (sort by ``sample``).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from gcs_tools.campaign.sample_flight import ROW_FIELDS
from gcs_tools.campaign.spec import PARAMETERS, Spec, SpecError

FLUSH_S = 2.0
FLUSH_ROWS = 50
_TYPES = {"int": pa.int64(), "float": pa.float64(), "str": pa.string(), "bool": pa.bool_()}


def schema(spec: Spec) -> pa.Schema:
    fields = [pa.field(name, _TYPES[kind]) for name, kind in ROW_FIELDS]
    for a in spec.axes:
        kind = PARAMETERS[a.name].kind
        fields.append(pa.field(f"p_{a.name}", pa.string() if kind == "level" else
                               pa.int64() if kind == "int" else pa.float64()))
    return pa.schema(fields)


class RunStore:
    def __init__(self, out: str | Path, spec: Spec) -> None:
        self.out = Path(out)
        self.runs = self.out / "runs"
        self.spec = spec
        self.schema = schema(spec)
        self._pending: list[dict] = []
        self._last_flush = time.monotonic()
        self._written: set[int] = set()
        self._part = 0
        self._open()

    def _open(self) -> None:
        manifest = self.out / "campaign.json"
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text())
            except (OSError, ValueError) as exc:
                raise SpecError(f"{manifest}: cannot be read ({exc}); give another --out") from None
            if old.get("digest") != self.spec.digest:
                raise SpecError(f"{self.out} holds campaign {old.get('name')!r} of another SPEC (digest "
                                f"{old.get('digest')}, this one {self.spec.digest}); give another --out")
        self.runs.mkdir(parents=True, exist_ok=True)
        (self.out / "spec.toml").write_text(self.spec.text)
        (self.out / "scenario.toml").write_text(self.spec.scenario_text)
        manifest.write_text(json.dumps({
            "name": self.spec.name, "digest": self.spec.digest, "n_samples": self.spec.n_samples,
            "spec_source": self.spec.source, "scenario_source": self.spec.scenario_source,
            "script_source": self.spec.script_source, "controllers": list(self.spec.controllers),
            "parameters": [a.name for a in self.spec.axes]}, indent=2))
        self._written = set(self.done())
        self._part = len(list(self.runs.glob("part-*.parquet")))

    def done(self) -> set[int]:
        """The samples already stored."""
        t = self.table(columns=["sample"])
        return set(t.column("sample").to_pylist()) if t is not None else set()

    def table(self, columns: list[str] | None = None) -> pa.Table | None:
        """Every stored row, each sample once, sorted by sample (None: none yet)."""
        parts = sorted(self.runs.glob("part-*.parquet"))
        if not parts:
            return None
        tables = [pq.read_table(p, columns=columns) for p in parts]
        t = pa.concat_tables(tables, promote_options="default")
        samples = t.column("sample").to_pylist()
        seen, keep = set(), []
        for i, k in enumerate(samples):
            if k not in seen:
                seen.add(k)
                keep.append(i)
        t = t.take(pa.array(keep, pa.int64()))
        return t.sort_by("sample")

    def add(self, row: dict) -> bool:
        """Keep ``row`` (False if its sample is stored already: flown twice, kept once)."""
        k = row["sample"]
        if k in self._written:
            return False
        self._written.add(k)
        self._pending.append(row)
        if len(self._pending) >= FLUSH_ROWS or time.monotonic() - self._last_flush >= FLUSH_S:
            self.flush()
        return True

    def flush(self) -> None:
        self._last_flush = time.monotonic()
        if not self._pending:
            return
        rows = [{f.name: r.get(f.name) for f in self.schema} for r in self._pending]
        table = pa.Table.from_pylist(rows, schema=self.schema)
        name = f"part-{self._part:06d}-{os.getpid()}.parquet"
        tmp = self.runs / f".{name}.tmp"
        pq.write_table(table, tmp)
        os.replace(tmp, self.runs / name)
        self._part += 1
        self._pending.clear()

    @property
    def count(self) -> int:
        return len(self._written)
