"""avservo.Plant and avservo.CameraPlant: the protocol of simulate(cfg, plant=...), checked at run time
(isinstance) and before a run (a plant lacking a method is refused, naming it, before the core calls it)."""
from __future__ import annotations

import numpy as np
import pytest

import avservo


class Still:
    """A plant that does not move; counts the calls the core makes."""

    def __init__(self, cfg):
        self.x = np.r_[cfg.initial.q, cfg.initial.qdot].astype(float)
        self.calls = 0

    def state(self):
        self.calls += 1
        return self.x

    def advance(self, t1, tau, t_out):
        self.calls += 1
        return np.tile(self.x, (len(t_out) + 1, 1))


def _cfg():
    return avservo.preset("default", {"solver.duration": 0.05, "sampling.mode": "sampled"})


def test_the_protocols_are_exported_and_runtime_checkable():
    assert avservo.Plant in vars(avservo).values() and "Plant" in avservo.__all__ and "CameraPlant" in avservo.__all__
    p = Still(_cfg())
    assert isinstance(p, avservo.Plant) and not isinstance(p, avservo.CameraPlant)
    p.image = lambda t, q: None
    assert isinstance(p, avservo.CameraPlant)
    assert not isinstance(object(), avservo.Plant)


def test_a_plant_that_follows_the_protocol_runs():
    p = Still(_cfg())
    res = avservo.simulate(_cfg(), plant=p)
    assert res.completed and p.calls > 1 and np.allclose(res.q, res.q[0])


@pytest.mark.parametrize("missing", ["state", "advance"])
def test_a_plant_lacking_a_method_is_refused_before_the_run_naming_it(missing):
    class Partial(Still):
        pass

    p = Partial(_cfg())
    setattr(p, missing, None)   # present but not callable counts as missing
    with pytest.raises(avservo.ConfigError, match=rf"has no method {missing}\(\)"):
        avservo.simulate(_cfg(), plant=p)
    assert p.calls == 0          # refused before the core called anything

    class Bare:
        def state(self):
            raise AssertionError("state() called: the check did not come first")

    with pytest.raises(avservo.ConfigError, match=r"Bare has no method advance\(\)"):
        avservo.simulate(_cfg(), plant=Bare())


def test_an_image_attribute_that_is_not_a_method_is_refused():
    p = Still(_cfg())
    p.image = [300.0, 300.0]
    with pytest.raises(avservo.ConfigError, match=r"Still.image is not a method"):
        avservo.simulate(_cfg(), plant=p)
    assert p.calls == 0


def test_the_mujoco_arms_are_plants():
    from avservo import mujoco as am
    arm = am.MujocoArm(_cfg())
    assert isinstance(arm, avservo.Plant) and not isinstance(arm, avservo.CameraPlant)
    assert issubclass(am.RenderedArm, am.MujocoArm) and callable(getattr(am.RenderedArm, "image", None))
