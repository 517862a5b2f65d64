"""analysis.studies.horizon_reach: its tasks lie where it says (distance and angle from the
nose of a straight swimmer at rest), and a run reports the distances the swimmer's nose
actually has from its target (checked against the receding-horizon result itself)."""

from __future__ import annotations

import pytest
import torch

from analysis.studies import horizon_reach as hr
from rhddp.settings import RecedingSettings
from rhddp.swimmer import Swimmer
from rhddp.swimmer.tasks import receding_solver


def test_tasks_place_each_target_at_its_distance_and_angle_from_straight_ahead():
    sw = Swimmer(4)
    x0, tg, pairs = hr.tasks(sw, [2.0, 5.0], [0.0, 90.0])
    assert pairs == [(2.0, 0.0), (2.0, 90.0), (5.0, 0.0), (5.0, 90.0)]
    off = tg - sw.nose(x0)
    torch.testing.assert_close(torch.linalg.vector_norm(off, dim=-1),
                               torch.tensor([2.0, 2.0, 5.0, 5.0], dtype=torch.float64))
    # the straight swimmer at rest has heading 0 and its nose points along (-1, 0)
    heading = torch.tensor([-1.0, 0.0], dtype=torch.float64)
    cos = (off @ heading) / torch.linalg.vector_norm(off, dim=-1)
    torch.testing.assert_close(cos, torch.tensor([1.0, 0.0, 1.0, 0.0], dtype=torch.float64),
                               atol=1e-12, rtol=0)


def test_run_reports_the_nose_distances_of_the_receding_result():
    got = hr.run(3, horizon=5, steps=12, distances=[1.0], angles=[30.0], limit=None)
    sw = Swimmer(3)
    x0, tg, _ = hr.tasks(sw, [1.0], [30.0])
    res = receding_solver(sw, RecedingSettings(horizon=5, steps=12, seed=0))(x0, tg, [0])
    d = torch.linalg.vector_norm(sw.nose(res.X[0]) - tg[0], dim=-1)
    row = got["tasks"][0]
    assert row["left_m"] == {}  # 12 steps: none of the report steps
    hit = torch.nonzero(d <= hr.REACH).flatten()
    assert row["first_within_step"] == (int(hit[0]) if len(hit) else None)
    end = 12 if row["first_within_step"] is None else row["first_within_step"]
    assert row["approach_m_per_s"] == pytest.approx(float(d[0] - d[end]) / (end * sw.dt),
                                                    abs=1e-3)
    assert got["horizon"] == 5 and got["limits"] == "none"


def test_bad_arguments_exit_naming_the_value(capsys):
    with pytest.raises(SystemExit) as e:
        hr.main(["--horizons", "0"])
    assert e.value.code != 0
    assert "--horizons must be >= 1, got 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        hr.main(["--distances", "-1"])
    assert "--distances must be > 0, got -1.0" in capsys.readouterr().err
