"""Parameter studies (`avservo sweep`): a TOML spec, its plan of runs, their execution in-process or on a
Dask cluster, a Parquet table of results, and resume after a crash or a kill.

Modules, in the order a sweep uses them: [`spec`][avservo.sweep.spec] (the spec; its field paths in
[`fields`][avservo.sweep.fields]), [`plan`][avservo.sweep.plan] (every run, validated before anything runs),
[`chunk`][avservo.sweep.chunk] (the one function that runs simulations, in-process or on a Dask worker),
[`store`][avservo.sweep.store] (Parquet parts, resume), [`runners`][avservo.sweep.runners] (threads, Dask),
[`execute`][avservo.sweep.execute] (the scheduler loop and [`sweep()`][avservo.sweep.execute.sweep]), [`reading`][avservo.sweep.reading]
(the table back as numpy columns and a summary); the figures in `figures` and the
progress bar in `progress`. Every public name of the first nine is importable from
``avservo.sweep`` itself (``from avservo import sweep as S; S.load_spec(...)``).
"""
from __future__ import annotations

from avservo.sweep.chunk import (  # noqa: F401
    STATUSES,
    run_chunk,
    worker_info,
)
from avservo.sweep.execute import (  # noqa: F401
    CHUNK_TARGET_S,
    CHUNK_FIRST,
    CHUNK_MAX,
    INFLIGHT_PER_WORKER,
    chunk_size,
    ExecStats,
    execute,
    record_invalid,
    sweep,
)
from avservo.sweep.fields import (  # noqa: F401
    Overrides,
    SpecError,
    PATH,
    parse_path,
    field_value,
    coerce,
    set_path,
    apply_overrides,
    flatten_set,
)
from avservo.sweep.metrics import (  # noqa: F401
    Metric,
    Run,
    METRICS,
    DEFAULT_METRICS,
    default_window,
    CONVERGED_DEFAULTS,
    converged,
    describe_converged,
)
from avservo.sweep.plan import (  # noqa: F401
    FORMAT,
    Plan,
    SweepWarning,
    design_points,
    make_plan,
)
from avservo.sweep.reading import (  # noqa: F401
    table_columns,
    group_reasons,
    summarize,
    to_xarray,
)
from avservo.sweep.runners import (  # noqa: F401
    ThreadRunner,
    DaskRunner,
)
from avservo.sweep.spec import (  # noqa: F401
    DESIGNS,
    Axis,
    Spec,
    parse_base,
    parse_spec,
    load_spec,
)
from avservo.sweep.store import (  # noqa: F401
    schema,
    chunk_table,
    StoreError,
    Store,
    load_results,
    load_signals,
)

__all__ = [
    "Overrides",
    "SpecError",
    "PATH",
    "parse_path",
    "field_value",
    "coerce",
    "set_path",
    "apply_overrides",
    "flatten_set",
    "DESIGNS",
    "Axis",
    "Spec",
    "parse_base",
    "parse_spec",
    "load_spec",
    "Metric",
    "Run",
    "METRICS",
    "DEFAULT_METRICS",
    "default_window",
    "CONVERGED_DEFAULTS",
    "converged",
    "describe_converged",
    "FORMAT",
    "Plan",
    "SweepWarning",
    "design_points",
    "make_plan",
    "STATUSES",
    "run_chunk",
    "worker_info",
    "schema",
    "chunk_table",
    "StoreError",
    "Store",
    "load_results",
    "load_signals",
    "ThreadRunner",
    "DaskRunner",
    "CHUNK_TARGET_S",
    "CHUNK_FIRST",
    "CHUNK_MAX",
    "INFLIGHT_PER_WORKER",
    "chunk_size",
    "ExecStats",
    "execute",
    "record_invalid",
    "sweep",
    "table_columns",
    "group_reasons",
    "summarize",
    "to_xarray",
]
