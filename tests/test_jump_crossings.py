"""analysis.studies.divergence.jump_crossings.crossing_parts: the first torque crossing of an
episode taken apart (docs/studies/divergence.md), against values worked out by hand."""

from __future__ import annotations

import math
from types import SimpleNamespace

import torch

from rhddp.library import TrajectoryLibrary
from rhddp.swimmer import Swimmer
from rhddp.swimmer.coordinates import internal_dim, internal_slices
from rhddp.swimmer.params import CU, CX
from rhddp.swimmer.system import swimmer_metadata


def _library():
    """3 links (nz = 9, m = 2): two trajectories of two points; point 2 has one large gain on
    the second relative angle for joint 1, and a smaller one on the target offset."""
    nz, m = internal_dim(3), 2
    K = torch.zeros(4, m, nz, dtype=torch.float64)
    sl = internal_slices(3)
    K[2, 1, sl["REL_ANG"].start + 1] = 40.0
    K[2, 1, sl["TARGET"].start] = 5.0
    K[2, 0, sl["ANGVEL"].start] = 1.0
    return TrajectoryLibrary(
        z=torch.zeros(4, nz, dtype=torch.float64), u=torch.zeros(4, m, dtype=torch.float64),
        K=K, trajectory=torch.tensor([0, 0, 1, 1]),
        metadata=swimmer_metadata(Swimmer(3), cx=CX, cu=CU))


def test_crossing_parts_names_the_block_the_switch_the_shape_and_the_jump():
    from analysis.studies.divergence.jump_crossings import _summary, crossing_parts

    lib = _library()
    sl = internal_slices(3)
    B, T, nz = 3, 6, internal_dim(3)
    internal = torch.zeros(B, T, nz, dtype=torch.float64)
    index = torch.zeros(B, T, dtype=torch.long)
    actions = torch.zeros(B, T, 2, dtype=torch.float64)
    # episode 0: on trajectory 0 until step 3, then point 2 (trajectory 1) with the second
    # relative angle 2π + 3 rad away (wrapped: 3 rad) and the target offset 2 m away
    index[0, 3:] = 2
    internal[0, 3, sl["REL_ANG"].start + 1] = 2 * math.pi + 3.0
    internal[0, 3, sl["TARGET"].start] = 2.0
    actions[0, 3] = torch.tensor([0.0, 130.0])
    actions[0, 4] = torch.tensor([0.0, 150.0])  # a later, larger crossing: not the first
    # episode 1: never over the bound
    actions[1] = 99.0
    # episode 2: on point 2 from the start, crossing at step 5 on joint 0 (angular velocity)
    index[2] = 2
    internal[2, 5, sl["ANGVEL"].start] = 120.0
    actions[2, 5] = torch.tensor([-120.0, 0.0])
    sim = SimpleNamespace(actions=actions, index=index, internal=internal)

    rows = crossing_parts(sim, lib, "wrapped", 100.0, jumps=[2], window=1)
    assert [r["episode"] for r in rows] == [0, 2]
    first, second = rows
    assert first["step"] == 3 and first["largest"] == "REL_ANG"
    assert abs(first["REL_ANG_Nm"] - 40.0 * 3.0) < 1e-9  # the wrapped 3 rad, not 2π + 3
    assert abs(first["TARGET_Nm"] - 10.0) < 1e-12 and first["ANGVEL_Nm"] == 0.0
    assert first["switched"] is True and abs(first["shape_rad"] - 3.0) < 1e-9
    assert first["after_jump"] is True  # step 3 is one step after the jump at 2
    assert second["step"] == 5 and second["largest"] == "ANGVEL"
    assert abs(second["ANGVEL_Nm"] - 120.0) < 1e-12
    assert second["switched"] is False and second["after_jump"] is False
    # the raw metric reads the full coil: 2π + 3 rad
    raw = crossing_parts(sim, lib, "raw", 100.0, jumps=[2], window=1)[0]
    assert abs(raw["REL_ANG_Nm"] - 40.0 * (2 * math.pi + 3.0)) < 1e-9

    s = _summary(rows)
    assert s["crossings"] == 2 and s["largest_part"] == {"REL_ANG": 1, "ANGVEL": 1}
    assert s["switched_trajectory"] == 1 and s["after_a_jump"] == 1
    assert s["shape_rad_over_pi_half"] == 1
    assert s["by_largest_switched_after_jump"] == {
        "ANGVEL, switched=False, after_jump=False": 1, "REL_ANG, switched=True, after_jump=True": 1}


def test_over_limit_share_counts_points_with_a_fast_joint():
    from analysis.studies.divergence.jump_crossings import over_limit_share

    lib = _library()
    w = internal_slices(3)["ANGVEL"]
    lib.z[0, w] = torch.tensor([0.0, 2.5, 2.5])    # joint 1 at 2.5 rad/s: over 2
    lib.z[1, w] = torch.tensor([1.0, -0.5, 0.4])   # 1.5 and 0.9: under
    lib.z[2, w] = torch.tensor([-1.0, 1.0, 1.0])   # exactly 2: not over
    assert over_limit_share(lib, 2.0) == 0.25
    assert over_limit_share(lib, 0.1) == 0.75


def test_study_page_quotes_the_crossing_files():
    """The numbers docs/studies/divergence.md quotes from
    analysis.studies.divergence.jump_crossings are the ones in the JSON files it links
    (docs/results/angvel_crossings_*.json)."""
    import json
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    text = " ".join((repo / "docs" / "studies" / "divergence.md").read_text().split())
    load = lambda name: json.loads(  # noqa: E731
        (repo / "docs" / "results" / f"angvel_crossings_{name}.json").read_text())
    two = [load(f"d10_s{s}") for s in range(3)]
    five = [load(f"d10_s{s}_w5") for s in range(3)]
    d5, w10 = load("d5_s2"), load("d10_s2_w10")
    slash = lambda xs: " / ".join(str(x) for x in xs)  # noqa: E731
    share = lambda rs: slash(f"{100 * r['library_points_over_limit']:.1f}" for r in rs)  # noqa: E731
    first = [r["first_crossing_step"] for r in two]
    torque = [r["reasons"].get("TORQUE", 0) for r in two]
    total = sum(torque)
    # every torque divergence is a crossing of the lifted runs, taken apart once
    assert [f["crossings"] for f in first] == torque
    assert [r["torque_bound_lifted"]["crossed_episodes"] for r in two] == torque
    after = [f["after_a_jump"] for f in first]
    then = sum(r["torque_bound_lifted"]["crossed_then_diverged"] for r in two + [d5])
    longest = max(r["torque_bound_lifted"]["longest_crossing_steps"] for r in two + [d5])
    quoted = [
        f"{slash(torque)} episodes crossed the torque bound",
        f"for at most {longest} step (at most "
        f"{max(r['torque_bound_lifted']['max_torque'] for r in two)} N m), and {then} of the "
        f"{total} then cross another bound",
        f"At 5 links (seed 2) {d5['reasons'].get('TORQUE', 0)} episodes crossed",
        f"In {sum(f['largest_part'].get('REL_ANG', 0) for f in first)} of all {total} the "
        "largest part",
        f"in {sum(f['shape_rad_over_pi_half'] for f in first)} the body's shape is more than "
        f"π/2 from the nearest point's in some joint (median "
        f"{slash(f['shape_rad_median'] for f in first)} rad)",
        f"{sum(after)} of the {total} ({slash(after)}) are on the step of a jump",
        f"{sum(f['switched_trajectory'] for f in first)} of the {total} are on a step whose "
        "nearest point",
        f"{slash(r['diverged'] for r in five)} episodes diverged against "
        f"{slash(r['diverged'] for r in two)} at 2 rad/s",
        f"{slash(r['reached'] for r in five)} of 3840 against "
        f"{slash(r['reached'] for r in two)}",
        f"faster than 2 rad/s at {share(two)} %",
        f"5 links seed 2: {100 * d5['library_points_over_limit']:.1f} %",
        f"over 5 rad/s are {share(five[:2])} %",
        f"{w10['diverged']} crossed and {w10['reached']} reached",
        f"`blow_ups`: {slash(r['blow_ups'] for r in two)} for seeds 0 / 1 / 2 at 10 links",
        f"`blow_ups_with_substeps`: {slash(r['blow_ups_with_substeps'] for r in two)})",
    ]
    for q in quoted:
        assert q in text, f"docs/studies/divergence.md should quote {q!r} (from the JSON files)"


def test_study_page_quotes_the_limited_library_file():
    """docs/studies/divergence.md's numbers from ``python -m
    analysis.studies.divergence.limited_library`` are the ones in
    docs/results/limited_library.json."""
    import json
    from pathlib import Path

    repo = Path(__file__).resolve().parents[1]
    text = " ".join((repo / "docs" / "studies" / "divergence.md").read_text().split())
    rows = json.loads((repo / "docs" / "results" / "limited_library.json").read_text())["rows"]
    assert [r["seed"] for r in rows] == [0, 1, 2]
    slash = lambda xs: " / ".join(str(x) for x in xs)  # noqa: E731
    get = lambda lib, lim, key, m="wrapped": slash(r[lib][m][lim][key] for r in rows)  # noqa: E731
    quoted = [
        f"{rows[0]['plain']['wrapped']['none']['episodes']} episodes each",
        f"reached the last target in {get('limited', 'limit', 'reached', 'folded')} episodes "
        f"against {get('plain', 'limit', 'reached', 'folded')} for the study's, and diverged in "
        f"{get('limited', 'limit', 'diverged', 'folded')} against "
        f"{get('plain', 'limit', 'diverged', 'folded')}",
        f"without limits they reached {get('limited', 'none', 'reached', 'folded')} against "
        f"{get('plain', 'none', 'reached', 'folded')} and diverged in "
        f"{get('limited', 'none', 'diverged', 'folded')} against "
        f"{get('plain', 'none', 'diverged', 'folded')}",
        f"under the limit they reached {get('limited', 'limit', 'reached')} against "
        f"{get('plain', 'limit', 'reached')} and diverged in "
        f"{get('limited', 'limit', 'diverged')} against {get('plain', 'limit', 'diverged')}",
        f"without limits they reached {get('limited', 'none', 'reached')} against "
        f"{get('plain', 'none', 'reached')} and diverged in {get('limited', 'none', 'diverged')}",
        "points over 2 rad/s: "
        + slash(f"{100 * r['limited']['points_over_limit']:.1f}" for r in rows) + " % of the "
        "limited trajectories'",
    ]
    for q in quoted:
        assert q in text, (f"docs/studies/divergence.md should quote {q!r} (from "
                           "limited_library.json)")
