"""Configs as docs/api.md describes them: dotted overrides, validation on every path (model_copy
too, assignment, validate()), booleans refused in number fields, the derived y_c0 and sgn_d when
camera.phi changes, and the documented signatures."""

from __future__ import annotations

import inspect
import math
import re
from pathlib import Path

import numpy as np
import pytest

import avservo
from avservo import ConfigError
from avservo.config import Camera

DOCS = Path(__file__).resolve().parents[1] / "docs" / "api.md"


# ---------------------------------------------------------------- dotted overrides
def test_dotted_overrides_equal_nested_ones():
    dotted = avservo.preset("default", {"camera.phi": 0.5, "control.gamma_1": 1e-5, "solver.duration": 3.0})
    nested = avservo.preset("default", {"camera": {"phi": 0.5}, "control": {"gamma_1": 1e-5}, "solver": {"duration": 3.0}})
    assert dotted == nested and dotted.camera.phi == 0.5


def test_dotted_and_nested_mix_in_order_and_index_one_entry():
    c = avservo.preset("default", {"camera": {"f": 0.01}, "camera.phi": 0.5, "initial.q[1]": 1.2,
                                   "solver": {"duration": 3.0}, "solver.duration": 4.0})
    assert (c.camera.f, c.camera.phi, c.solver.duration) == (0.01, 0.5, 4.0)  # the later value wins
    assert c.initial.q == (avservo.preset("default").initial.q[0], 1.2)
    # a section given dotted and nested keys, and another kind of reference built from dotted keys
    r = avservo.with_overrides(c, {"reference.kind": "constant", "reference.value": [300.0, 310.0]})
    assert r.reference.kind == "constant" and r.reference.value == (300.0, 310.0)
    assert c.reference.kind == "paper"  # with_overrides leaves its argument alone
    # nested dicts may hold dotted keys too; TOML quoted keys reach the same path
    assert avservo.preset("default", {"camera": {"y_c0": [1.0, 2.0]}, "solver": {"t_eval": None}}).camera.y_c0 == (1.0, 2.0)


def test_dotted_overrides_in_a_toml_file(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text('preset = "default"\n"camera.phi" = 0.25\n[solver]\nduration = 2.0\n')
    c = avservo.load_config(p)
    assert c.camera.phi == 0.25 and c.solver.duration == 2.0


@pytest.mark.parametrize("over, msg", [
    ({"camera.phy": 1.0}, "unknown config key 'camera.phy'; valid keys here: Z, alpha_1, alpha_2, f, phi, y_c0"),
    ({"kamera.phi": 1.0}, "unknown config key 'kamera'"),
    ({"camera..phi": 1.0}, "bad config key 'camera..phi'"),
    ({"initial.q[2]": 1.0}, "initial.q[2]: index out of range; initial.q has 2 entries"),
    ({"camera.y_c0[0]": 1.0}, "camera.y_c0 is auto, not a vector"),
    ({"camera.phi": 2.0}, "camera.phi = 2: must be in (-pi/2, pi/2)"),
])
def test_bad_dotted_overrides_name_the_key(over, msg):
    with pytest.raises(ConfigError) as ei:
        avservo.preset("default", over)
    assert msg in str(ei.value)


# ---------------------------------------------------------------- every path validates
def test_model_copy_validates_types_and_ranges():
    c = avservo.preset("default")
    assert c.model_copy(update={"solver.duration": 5.0}).solver.duration == 5.0
    assert c.model_copy(update={"solver": {"duration": 6.0}}).solver.duration == 6.0
    assert c.solver.duration == 100.0
    with pytest.raises(ConfigError, match=r"camera.phi = 3: must be in \(-pi/2, pi/2\)"):
        c.model_copy(update={"camera": c.camera.model_copy(update={"phi": 3.0})})  # the section copy: types only
    with pytest.raises(ConfigError, match="solver.duration"):
        c.model_copy(update={"solver.duration": -1.0})
    with pytest.raises(ValueError):  # pydantic's ValidationError is a ValueError
        c.camera.model_copy(update={"phi": "steep"})
    with pytest.raises(ConfigError, match="unknown config key"):
        c.model_copy(update={"solver.durration": 5.0})


def test_assignment_checks_the_type_at_once_and_validate_the_ranges():
    c = avservo.preset("default")
    with pytest.raises(ValueError, match="valid number"):
        c.camera.phi = "steep"  # type: ignore[assignment]
    with pytest.raises(ValueError, match="not a boolean"):
        c.camera.phi = True
    with pytest.raises(ValueError):
        c.control.K_D = (1.0, 2.0, 3.0)  # type: ignore[assignment]
    assert c.camera.phi == 1.0 and c.validate() is c
    c.camera.phi = 0.5
    assert c.validate() is c and avservo.simulate(avservo.with_overrides(c, {"solver.duration": 0.1})).completed
    c.camera.phi = 3.0  # a range: refused by validate() and by any run
    with pytest.raises(ConfigError, match=r"camera.phi = 3: must be in \(-pi/2, pi/2\)"):
        c.validate()
    with pytest.raises(ConfigError, match="camera.phi"):
        avservo.simulate(c)
    with pytest.raises(ConfigError, match="camera.phi"):
        avservo.Controller(c)
    c.camera.phi = 1.0
    c.solver.t_eval = [0.0, 0.5]
    c.solver.t_eval.append("x")  # type: ignore[arg-type]  # in place: only validate() sees it
    with pytest.raises(ConfigError, match="solver.t_eval"):
        c.validate()


def test_a_section_assigned_whole_is_validated_and_not_shared():
    c = avservo.preset("default")
    cam = Camera(**{**c.camera.model_dump(), "phi": 0.3})
    c.camera = cam
    assert c.camera == cam and c.camera is not cam
    cam.phi = 0.4
    assert c.camera.phi == 0.3
    bad = Camera.model_construct(**{**c.camera.model_dump(), "phi": "steep"})  # unvalidated on purpose
    with pytest.raises(ValueError):
        c.camera = bad
    d = avservo.Config(**{**dict(c), "camera": cam})
    assert d.camera is not cam


@pytest.mark.parametrize("over", [
    {"camera.phi": True}, {"camera.f": False}, {"control.K_D": [200.0, True]}, {"solver.max_steps": True},
    {"control.Gamma": [20.0, 20.0, True, 20.0, 20.0]}, {"sampling.seed": True}, {"vision.rate": np.bool_(True)},
    {"reference.kind": "sinusoids", "reference.offset": [1.0, 2.0],
     "reference.terms": [{"amplitude": [1.0, 1.0], "omega": True, "phase": [0.0, 0.0]}]},
])
def test_booleans_are_refused_in_number_fields(over):
    with pytest.raises(ConfigError, match="expected a number, not a boolean"):
        avservo.preset("default", over)
    d = avservo.preset("default").model_dump()
    for k, v in over.items():  # the same through simulate(dict)
        sec, _, key = k.partition(".")
        d[sec][key] = v
    with pytest.raises(ConfigError, match="not a boolean"):
        avservo.simulate(d)


def test_boolean_fields_still_take_booleans():
    c = avservo.preset("default", {"supervisor.freeze_on_saturation": True, "kelly.feedforward": False})
    assert c.supervisor.freeze_on_saturation is True and c.kelly.feedforward is False
    c.supervisor.freeze_on_saturation = False
    assert c.validate().supervisor.freeze_on_saturation is False
    assert avservo.preset("default", {"solver.max_steps": 5000}).solver.max_steps == 5000
    assert avservo.preset("default", {"camera.phi": 1}).camera.phi == 1.0  # an integer is a number


# ---------------------------------------------------------------- camera.phi, y_c0, sgn_d
def test_phi_moves_the_auto_offset_and_an_explicit_one_keeps_the_mount():
    base = avservo.preset("default", {"solver.duration": 0.05})
    y0 = avservo.resolved_y_c0(base)
    np.testing.assert_allclose(y0, avservo.simulate(base).y_c0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(y0, (-229.85, 179.93), atol=0.01)  # docs/api.md
    auto = avservo.with_overrides(base, {"camera.phi": 0.5})
    ra = avservo.simulate(auto)
    np.testing.assert_allclose(ra.y_c0, (-236.98, 503.56), atol=0.01)  # moved with the camera
    np.testing.assert_allclose(ra.y_c0, avservo.resolved_y_c0(auto), atol=1e-9)
    assert np.all(np.abs(ra.e_c[0]) < 1e-9)  # the start stays on the desired point
    mount = avservo.with_overrides(base, {"camera.phi": 0.5, "camera.y_c0": list(y0)})
    rm = avservo.simulate(mount)
    np.testing.assert_array_equal(rm.y_c0, y0)
    np.testing.assert_allclose(rm.e_c[0], (7.13, -323.63), atol=0.01)  # docs/api.md


@pytest.mark.parametrize("phi", [-1.5, -1.0, 0.0, 0.5, 1.0, 1.5])
def test_phi_does_not_change_the_auto_sign_of_d(phi):
    c = avservo.preset("default", {"camera.phi": phi, "solver.duration": 0.02})
    np.testing.assert_array_equal(avservo.resolved_sgn_d(c), (1.0, -1.0))
    np.testing.assert_array_equal(avservo.simulate(c).sgn_d, (1.0, -1.0))
    flipped = avservo.with_overrides(c, {"camera.Z": 0.632, "camera.y_c0": [300.0, 300.0]})
    np.testing.assert_array_equal(avservo.resolved_sgn_d(flipped), (-1.0, 1.0))
    K = avservo.camera_matrix(c)
    m = avservo.sdu(K).minors
    f, Z, a1, a2 = c.camera.f, c.camera.Z, c.camera.alpha_1, c.camera.alpha_2
    assert m[0] == pytest.approx(-(f / Z) * a1 * math.cos(phi), rel=1e-12)
    assert m[1] == pytest.approx(-((f / Z) ** 2) * a1 * a2, rel=1e-12)


# ---------------------------------------------------------------- docs/api.md matches the code
def test_documented_call_signatures_match():
    text = DOCS.read_text()
    for name in ("provenance", "preset", "with_overrides", "simulate", "simulate_many", "load_result"):
        params = set(inspect.signature(getattr(avservo, name)).parameters)
        for m in re.finditer(rf"avservo\.{name}\(([^)]*)\)", text):
            for kw in re.findall(r"(\w+)\s*=", m.group(1)):
                assert kw in params, f"docs/api.md: avservo.{name}(... {kw}= ...) but the signature is {params}"
    assert 'avservo.provenance(preset_name="default")' in text


def test_documented_config_examples_run():
    """The code lines of docs/api.md's Configs block that need no file."""
    block = DOCS.read_text().split("## Configs", 1)[1].split("```python", 1)[1].split("```", 1)[0]
    dict_or_toml_dict = avservo.preset("default").model_dump()
    ns = {"avservo": avservo, "dict_or_toml_dict": dict_or_toml_dict}
    code = "\n".join(line for line in block.splitlines() if "->" not in line and "file.toml" not in line)
    exec(code, ns)  # noqa: S102
    assert ns["cfg"].camera.phi == 0.5 and ns["cfg2"].solver.duration == 5
