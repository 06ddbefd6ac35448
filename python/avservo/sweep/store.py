"""Storage of a sweep: DIR/sweep.json (the plan's fingerprint), one Parquet part per finished chunk in
DIR/parts/ (written to a temporary name, then renamed), the merged DIR/results.parquet. The set of part
files is the sweep's state: a re-run reads the run ids they hold and runs the rest.

pyarrow is imported only by this module's functions, so a Dask worker that runs
[`avservo.sweep.chunk.run_chunk()`][avservo.sweep.chunk.run_chunk] does not import it.
"""
from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Optional, Sequence

import numpy as np

from avservo._extras import need as _need
from avservo.sweep.metrics import METRICS
from avservo.sweep.plan import FORMAT, Plan
from avservo.sweep.spec import Axis

if TYPE_CHECKING:
    import pyarrow as pa


def _axis_type(axis: Axis, values: Iterable[Any]) -> pa.DataType:
    import pyarrow as pa
    vals = [v for v in values]
    if all(isinstance(v, bool) for v in vals):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return pa.float64()
    if all(isinstance(v, str) for v in vals):
        return pa.string()
    if all(isinstance(v, (list, tuple)) and all(isinstance(x, (int, float)) for x in v) for v in vals):
        return pa.list_(pa.float64())
    return pa.string()  # mixed (e.g. "auto" and pairs): stored as JSON text


def schema(plan: Plan) -> pa.Schema:
    """Columns of the results table, in order."""
    import pyarrow as pa
    fields: list[pa.Field[Any]] = [pa.field("run_id", pa.int64()), pa.field("point", pa.int64())]
    for a in plan.spec.axes:
        fields.append(pa.field(a.name, _axis_type(a, (p[a.name] for p in plan.points))))
    fields += [pa.field("seed", pa.int64()), pa.field("status", pa.string()), pa.field("converged", pa.bool_()),
               pa.field("reason", pa.string()),
               pa.field("t_stop", pa.float64())]
    fields += [pa.field(m, pa.float64()) for m in plan.spec.metrics]
    fields += [pa.field("wall_s", pa.float64()), pa.field("n_rhs", pa.int64())]
    meta: dict[bytes | str, bytes | str]
    meta = {"avservo.sweep": json.dumps({"format": FORMAT, "fingerprint": plan.fingerprint,
                                         "metrics": {m: {"unit": METRICS[m].unit, "doc": METRICS[m].doc}
                                                     for m in plan.spec.metrics},
                                         "axes": [a.name for a in plan.spec.axes],
                                         "axis_fields": {a.name: list(a.fields) for a in plan.spec.axes},
                                         "converged": plan.spec.converged})}
    return pa.schema(fields, metadata=meta)


def chunk_table(plan: Plan, cols: Mapping[str, Any], sch: Optional[pa.Schema] = None) -> pa.Table:
    """A pyarrow table (schema of [`schema()`][avservo.sweep.store.schema]) from the columns run_chunk returned."""
    import pyarrow as pa
    sch = sch if sch is not None else schema(plan)
    rid = np.asarray(cols["run_id"], dtype=np.int64)
    pts = rid // plan.spec.n_seeds
    data: dict[str, Any] = {"run_id": rid, "point": pts}
    for a in plan.spec.axes:
        typ = sch.field(a.name).type
        vals = [plan.points[int(p)][a.name] for p in pts]
        data[a.name] = [json.dumps(v) if (pa.types.is_string(typ) and not isinstance(v, str)) else v for v in vals]
    data["seed"] = np.array([plan.run(int(r))[1] for r in rid], dtype=np.int64)
    data["status"], data["reason"] = list(cols["status"]), list(cols["reason"])
    data["converged"] = np.asarray(cols["converged"], dtype=bool)
    for k in ("t_stop", *plan.spec.metrics, "wall_s"):
        x = np.asarray(cols[k], dtype=float)
        data[k] = pa.array(x, mask=~np.isfinite(x), type=pa.float64())
    data["n_rhs"] = pa.array(np.asarray(cols["n_rhs"], dtype=np.int64), mask=np.asarray(cols["n_rhs"]) < 0)
    return pa.table({f.name: pa.array(data[f.name], type=f.type) if not isinstance(data[f.name], pa.Array)
                     else data[f.name] for f in sch}, schema=sch)


class StoreError(Exception):
    """The output directory cannot take this sweep (another sweep, in use, or unreadable)."""


class Store:
    """The files of one sweep in DIR (see the module docstring). Only the process that runs the sweep
    writes them; an exclusive lock on DIR/.lock keeps a second process out."""

    def __init__(self, out: str | Path) -> None:
        _need("pyarrow", "avservo.study")  # the store is Parquet: a missing pyarrow names its extra
        self.out = Path(out)
        self.parts = self.out / "parts"
        self.sigdir = self.out / "signals"
        self.manifest = self.out / "sweep.json"
        self.results = self.out / "results.parquet"
        self._lock: Any = None  # a filelock.FileLock while held
        self._seq = 0
        self._schema: Optional[pa.Schema] = None
        self.set_aside: list[tuple[Path, str]] = []   # parts the last done_ids() renamed *.bad, and why

    # -- opening
    def lock(self) -> None:
        """Take the directory's lock (StoreError if another sweep holds it): an exclusive ``filelock``
        on DIR/.lock (flock on POSIX, LockFileEx on Windows), released by the system if the process dies."""
        filelock = _need("filelock", "avservo sweep")
        self.out.mkdir(parents=True, exist_ok=True)
        lk = filelock.FileLock(self.out / ".lock", timeout=0, thread_local=False)
        try:
            lk.acquire()
        except filelock.Timeout:
            raise StoreError(f"output directory '{self.out}' is in use by another avservo sweep") from None
        self._lock = lk

    def unlock(self) -> None:
        """Release the lock."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    OWN = ("sweep.json", "spec.toml", "base.toml", "parts", "signals", "figures", "results.parquet", "summary.md",
           "summary.json", ".lock")

    def only_ours(self) -> bool:
        """DIR holds nothing but this module's files (e.g. a sweep killed before its manifest was written)."""
        if not self.out.is_dir():
            return True
        return all(p.name in self.OWN or (p.name.startswith(".") and p.name.endswith(".tmp"))
                   for p in self.out.iterdir())

    def existing(self) -> Optional[dict[str, Any]]:
        """The manifest of the sweep stored here, or None."""
        if not self.manifest.exists():
            return None
        try:
            man: dict[str, Any] = json.loads(self.manifest.read_text(encoding="utf-8"))
            return man
        except (OSError, ValueError) as e:
            raise StoreError(f"'{self.manifest}' is unreadable ({e}); use --force to start the sweep over") from None

    def clear(self) -> None:
        """Remove this module's files from DIR (for --force), leaving other files alone."""
        import shutil
        for d in (self.parts, self.sigdir, self.out / "figures"):
            if d.is_symlink():  # removing it whole would follow the link out of DIR: refused
                raise StoreError(f"'{d}' is a symbolic link; --force removes only files inside '{self.out}': remove "
                                 "the link yourself, or choose another --out")
        for d in (self.parts, self.sigdir, self.out / "figures"):
            if d.is_dir():
                shutil.rmtree(d)
        for f in (self.results, self.manifest, self.out / "summary.md", self.out / "summary.json",
                  self.out / "spec.toml", self.out / "base.toml"):
            if f.exists():
                f.unlink()

    def start(self, plan: Plan, *, signals: Optional[Sequence[str]], command: str) -> None:
        """Write the manifest (once, before any run) and the spec/base copies."""
        import avservo.api
        import avservo.config
        import avservo._version
        from avservo import atomic

        self.parts.mkdir(parents=True, exist_ok=True)
        if signals:
            self.sigdir.mkdir(exist_ok=True)
        sp = plan.spec
        man = {"format": FORMAT, "fingerprint": plan.fingerprint, "avservo": avservo._version.__version__,
               "name": sp.name, "n_points": plan.n_points, "n_runs": plan.n_runs, "n_seeds": sp.n_seeds,
               "design": sp.design, "axes": [{"name": a.name, "fields": list(a.fields), "source": a.source,
                                              "scale": a.scale} for a in sp.axes],
               "metrics": list(sp.metrics), "window": sp.window, "signals": list(signals) if signals else None,
               "base": sp.base_source, "base_file": _file_record(sp.base_file, sp.base_outside), "command": command,
               "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        self.write_copies(plan)
        atomic.write_text(self.manifest, json.dumps(man, indent=1))  # last: it marks the directory as this sweep's

    def write_copies(self, plan: Plan) -> None:
        """DIR/spec.toml and DIR/base.toml (the spec as given, its resolved base config)."""
        import avservo.api
        import avservo.config
        import avservo._version
        from avservo import atomic
        if plan.spec.text is not None:
            atomic.write_text(self.out / "spec.toml", plan.spec.text)
        atomic.write_text(self.out / "base.toml", avservo.config.dump_config(plan.spec.base))

    def _part_files(self, d: Path) -> list[Path]:
        return sorted(d.glob("part-*.parquet")) if d.is_dir() else []

    def check_results_file(self) -> None:
        """StoreError if DIR/results.parquet exists and is not a regular file (a directory, say): the merge
        could not replace it, and it is not this module's to remove."""
        r = self.results
        if (r.exists() or r.is_symlink()) and (r.is_symlink() or not r.is_file()):
            raise StoreError(f"'{r}' is not a regular file; move it away (the results are in '{self.parts}') and "
                             "re-run the same command")

    def done_ids(self, fingerprint: Optional[str] = None, *, plan: Optional[Plan] = None) -> set[int]:
        """Run ids in the finished part files; leftover temporary files are removed. Every part is read
        whole (each data page decoded), so a damaged one is set aside (renamed *.bad, listed in
        `set_aside`) and its runs are run again. With ``plan``, a part must also have every column of
        the plan's table, run ids of the plan only, each once, and (with --signals) a readable signals part
        of the same runs; one that does not is set aside too. With ``fingerprint`` (``plan``'s by default),
        a part written by another sweep (its schema metadata) is refused (StoreError): nothing is renamed."""
        import pyarrow.parquet as pq
        if plan is not None and fingerprint is None:
            fingerprint = plan.fingerprint
        self.check_results_file()
        for d in (self.parts, self.sigdir):
            if d.is_dir():
                for tmp in d.glob(".*.tmp"):
                    tmp.unlink(missing_ok=True)
        need = set(schema(plan).names) if plan is not None else {"run_id"}
        done: set[int] = set()
        seq = 0
        bad: list[tuple[Path, str]] = []
        for f in self._part_files(self.parts):
            seq = max(seq, int(re.sub(r"\D", "", f.stem) or 0))
            try:
                tab = pq.read_table(f)  # every page: a damaged page fails here, not in the merge
                meta = json.loads((tab.schema.metadata or {}).get(b"avservo.sweep", b"{}"))
            except Exception as e:  # noqa: BLE001 - a damaged file (any of pyarrow's errors): its runs are redone
                bad.append((f, f"unreadable: {type(e).__name__}"))
                continue
            if fingerprint is not None and meta.get("fingerprint") != fingerprint:
                raise StoreError(f"'{f}' belongs to another sweep (fingerprint {meta.get('fingerprint')}); use "
                                 "--force to start over, or choose another --out")
            why = self._part_problem(tab, need, plan)
            if why is None and plan is not None and self.sigdir.is_dir() and (self.sigdir / f.name).exists():
                why = self._signals_problem(self.sigdir / f.name, tab)
            if why is not None:
                bad.append((f, why))
                continue
            done.update(int(i) for i in tab.column("run_id").to_numpy())  # checked: integers, no null
        for f, why in bad:
            f.rename(f.with_suffix(".parquet.bad"))
            s = self.sigdir / f.name
            if s.exists():
                s.rename(s.with_suffix(".parquet.bad"))
        self.set_aside = [(f.with_suffix(".parquet.bad"), why) for f, why in bad]
        self._seq = seq
        return done

    @staticmethod
    def _part_problem(tab: pa.Table, need: set[str], plan: Optional[Plan]) -> Optional[str]:
        """Why a readable part cannot be taken as finished runs, or None."""
        missing = sorted(need - set(tab.column_names))
        if missing:
            return f"missing column {missing[0]!r}"
        rid = tab.column("run_id")
        if rid.null_count:
            return "a null run_id"
        ids = np.asarray(rid.to_numpy(zero_copy_only=False))
        if ids.dtype.kind not in "iu":
            return f"run_id of type {rid.type}"
        if np.unique(ids).size != ids.size:
            return "a run_id twice"
        if plan is not None and ids.size and (int(ids.min()) < 0 or int(ids.max()) >= plan.n_runs):
            out = ids[(ids < 0) | (ids >= plan.n_runs)]
            return f"run id {int(out[0])} outside the plan's 0..{plan.n_runs - 1}"
        return None

    @staticmethod
    def _signals_problem(path: Path, tab: pa.Table) -> Optional[str]:
        import pyarrow.parquet as pq
        try:
            st = pq.read_table(path)
            ids = set(st.column("run_id").to_pylist())
        except Exception as e:  # noqa: BLE001 - a damaged signals file: the chunk's runs are redone
            return f"its signals part is unreadable ({type(e).__name__})"
        ok_rows = {int(r) for r, s in zip(tab.column("run_id").to_numpy(), tab.column("status").to_pylist())
                   if s == "ok"} if "status" in tab.column_names else set()
        if not ok_rows <= ids:
            return "its signals part lacks runs of the part"
        return None

    def write_part(self, plan: Plan, cols: Mapping[str, Any], sig: Optional[Mapping[int, Mapping[str, np.ndarray]]]) -> Path:
        """Write one chunk's rows (and signals) as a part file, atomically; its path."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        from avservo import atomic

        if self._schema is None:
            self._schema = schema(plan)
        self._seq += 1
        name = f"part-{self._seq:06d}.parquet"
        if sig:  # signals first: a part in parts/ means its runs are complete, signals included
            rows = sorted(sig)
            keys = list(sig[rows[0]])
            st = pa.table({"run_id": pa.array(rows, type=pa.int64()),
                           **{k: pa.array([sig[r][k] for r in rows], type=pa.list_(pa.float64())) for k in keys}})
            atomic.write_with(self.sigdir / name, lambda p: pq.write_table(st, p, compression="zstd"), suffix=".parquet")
        tab = chunk_table(plan, cols, self._schema)
        atomic.write_with(self.parts / name, lambda p: pq.write_table(tab, p, compression="zstd"), suffix=".parquet")
        return self.parts / name

    def merge(self, plan: Plan) -> pa.Table:
        """DIR/results.parquet: every part, one row per run, sorted by run_id (duplicates dropped)."""
        import pyarrow as pa
        import pyarrow.parquet as pq
        from avservo import atomic

        self.check_results_file()
        sch = schema(plan)
        tabs = [pq.read_table(f).select(sch.names).cast(sch) for f in self._part_files(self.parts)]
        tab = pa.concat_tables(tabs) if tabs else sch.empty_table()
        tab = _dedupe_sorted(tab)
        atomic.write_with(self.results, lambda p: pq.write_table(tab, p, compression="zstd"), suffix=".parquet")
        return tab


def _file_record(path: Optional[Path], outside: bool) -> Optional[dict[str, Any]]:
    """The base config file's provenance: its resolved path, SHA-256, and whether it is outside the working
    directory (None without a base config file)."""
    if path is None:
        return None
    import hashlib
    try:
        sha: Optional[str] = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        sha = None
    return {"path": str(path), "sha256": sha, "outside_working_directory": outside}


def _dedupe_sorted(tab: pa.Table) -> pa.Table:
    import pyarrow.compute as pc
    tab = tab.take(pc.sort_indices(tab, sort_keys=[("run_id", "ascending")]))
    rid = tab.column("run_id").to_numpy()
    if rid.size > 1 and np.any(rid[1:] == rid[:-1]):
        keep = np.concatenate([[True], rid[1:] != rid[:-1]])
        tab = tab.filter(keep)
    return tab


def load_results(out: str | Path) -> pa.Table:
    """The results table of a sweep directory (results.parquet, or the parts of an unfinished sweep)."""
    _need("pyarrow", "avservo.study")
    import pyarrow.parquet as pq
    out = Path(out)
    if (out / "results.parquet").exists():
        return pq.read_table(out / "results.parquet")
    import pyarrow as pa
    tabs = [pq.read_table(f) for f in sorted((out / "parts").glob("part-*.parquet"))]
    if not tabs:
        raise FileNotFoundError(f"no results in '{out}'")
    return _dedupe_sorted(pa.concat_tables(tabs, promote_options="permissive"))


def load_signals(out: str | Path, run_id: int) -> dict[str, np.ndarray]:
    """Signals of one run of a sweep run with --signals: {'t': ..., 'e_c_1': ..., ...}."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq
    for f in sorted((Path(out) / "signals").glob("part-*.parquet")):
        tab = pq.read_table(f)
        m = pc.equal(tab.column("run_id"), int(run_id))  # type: ignore[call-overload]  # stubs lack Python scalars
        sub = tab.filter(m)
        if sub.num_rows:
            return {k: np.asarray(sub.column(k)[0].as_py(), dtype=float) for k in sub.column_names if k != "run_id"}
    raise KeyError(f"no signals stored for run {run_id} in '{out}' (was the sweep run with --signals?)")
