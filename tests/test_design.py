"""avservo.design: the designed variant reproduces bit for bit, explains every setting it changes, holds a
30 Hz / 66 ms camera where the paper's scheme as configured fails, and the search never returns worse than
the default design on its own score."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo.config import flatten
from avservo.design import Design, read_reasons

CAMERA = {"sampling.mode": "sampled", "vision.rate": 30.0, "vision.latency": 0.066, "vision.noise_std": 0.5,
          "solver.duration": 6.0}


@pytest.fixture(scope="module")
def designed() -> Design:
    return avservo.design(avservo.preset("default", CAMERA), explain=True)


def test_design_is_a_function_of_the_config(designed: Design) -> None:
    again = avservo.design(avservo.preset("default", CAMERA))
    assert again == designed.config


def test_designed_config_reproduces_bit_for_bit(designed: Design, tmp_path: Path) -> None:
    p = tmp_path / "designed.toml"
    p.write_text(designed.to_toml())
    loaded = avservo.load_config(p)
    assert loaded == designed.config
    a, b = avservo.simulate(designed.config), avservo.simulate(loaded)
    for name in ("e_c", "tau", "theta_1", "theta_2", "a_hat"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def test_every_changed_field_has_a_reason(designed: Design, tmp_path: Path) -> None:
    before = flatten(avservo.preset("default", CAMERA))
    after = flatten(designed.config)
    changed = {k for k in after if before.get(k) != after[k]}
    explained = {r.field for r in designed.reasons}
    assert changed and changed <= explained
    kept = read_reasons(designed.to_toml())
    assert len(kept) == len(designed.reasons) and all(": " in ln for ln in kept)


def test_designed_variant_holds_where_the_paper_fails(designed: Design) -> None:
    paper = avservo.simulate(avservo.preset("default", CAMERA), on_divergence="return")
    ours = avservo.simulate(designed.config, on_divergence="return")
    assert not paper.completed or np.nanmax(np.abs(paper.e_c)) > 100.0
    assert ours.completed
    last = ours.t >= 4.0
    assert np.sqrt(np.mean(np.sum(ours.e_c[last] ** 2, axis=1))) < 3.0


def test_search_starts_from_the_default_and_is_seeded() -> None:
    import optuna  # noqa: F401  - the search needs it (scripts/setup installs it): missing is a setup failure
    cfg = avservo.preset("default", {**CAMERA, "solver.duration": 2.0})
    kw = dict(trials=3, seeds=(0,), duration=2.0, seed=1)
    a = avservo.design(cfg, search=True, explain=True, **kw)
    b = avservo.design(cfg, search=True, explain=True, **kw)
    assert a.config == b.config
    assert a.analysis["search_best"] <= a.analysis["search_default"]
