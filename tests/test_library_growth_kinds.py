"""analysis.studies.library_growth's library kinds: a run's kind names what sets it apart from
the study's grown libraries (the suffixes of the module docstring), so that rows of different
libraries or controllers never pool into one cell of the growth tables."""

from __future__ import annotations

from types import SimpleNamespace as Ns

import pytest

from analysis.studies import library_growth as lg


def _run(*, horizon=lg.STUDY_HORIZON, swum=2.0, refine=2.0, refcap=None, k=1, weight=1.0,
         cap=5.0, size=81, fraction=0.5):
    lim = Ns(angular_velocity=refine, torque=None)
    return Ns(library=Ns(limits=Ns(angular_velocity=swum), refine_fraction=fraction, size=size,
                         refine_limits=[lim] if refine is not None else [],
                         refine_gain_cap=refcap),
              receding=Ns(horizon=horizon),
              evaluate=Ns(k=k, target_weight=weight, gain_cap=cap))


@pytest.mark.parametrize("kw, kind", [
    ({}, "swum_limited_trained_limited_cap5"),
    ({"horizon": 80}, "swum_limited_trained_limited_h80_cap5"),
    ({"horizon": 80, "refcap": 5.0}, "swum_limited_trained_limited_refcap5_h80_cap5"),
    ({"weight": 0.5}, "swum_limited_trained_limited_w0.5_cap5"),
    ({"swum": None, "refine": None, "cap": None}, "plain"),
    ({"swum": None, "refine": None, "cap": 10.0}, "plain_capped"),
    ({"swum": None, "refine": None, "fraction": 0.0}, "rest_cap5"),
])
def test_kind_names_each_difference_from_the_study(kw, kind):
    assert lg._kind(_run(**kw)) == kind


def test_kinds_of_the_study_horizon_and_another_differ():
    assert lg._kind(_run(horizon=40)) != lg._kind(_run(horizon=80))
