"""analysis.studies.library_growth's ``--keep``: rows of the earlier file whose kind and limit
setting the new runs lack are kept as they were, the runs' own rows replace the file's, and a
file of other links or another schedule is refused naming both."""

from __future__ import annotations

import json

import pytest

from analysis.studies import library_growth as lg


def _row(kind, limits, size, reached):
    return {"kind": kind, "limits": limits, "size": size, "reached": reached,
            "episodes": 512, "diverged": 0}


def _data(rows, online=None, links=10, schedule="study"):
    return {"links": links, "schedule": schedule, "rows": rows, "online": online,
            "online_limited": None}


def test_keep_rows_keeps_the_kinds_the_runs_lack_and_replaces_the_rest():
    old = _data([_row("plain", "none", 6, 300), _row("plain", "none", 11, 310),
                 _row("capped", "none", 6, 1)], online={"episodes": 256})
    new = _data([_row("capped", "none", 6, 400), _row("capped", "none", 11, 410)])
    got = lg.keep_rows(new, old)
    by = {(r["kind"], r["size"]): r["reached"] for r in got["rows"]}
    assert by == {("plain", 6): 300, ("plain", 11): 310, ("capped", 6): 400,
                  ("capped", 11): 410}
    assert got["kept"] == ["plain, none"]
    assert got["online"] == {"episodes": 256}  # the runs had no online rows of their own


def test_keep_rows_forgets_a_kept_kind_once_its_runs_are_back():
    old = _data([_row("plain", "none", 6, 300)])
    old["kept"] = ["plain, none"]
    got = lg.keep_rows(_data([_row("plain", "none", 6, 333)]), old)
    assert got["kept"] == [] and got["rows"][0]["reached"] == 333


@pytest.mark.parametrize("key, value", [("links", 5), ("schedule", "wide")])
def test_keep_rows_refuses_another_file(key, value):
    old = _data([], **{key: value})
    with pytest.raises(SystemExit, match=f"file's {key} is {value!r}"):
        lg.keep_rows(_data([]), old)


def test_keep_needs_write(capsys):
    with pytest.raises(SystemExit) as e:
        lg.main(["--keep"])
    assert e.value.code != 0 and "--write" in capsys.readouterr().err


def test_no_runs_leave_the_file_as_it_was(tmp_path):
    # no runs at all: the error names the missing runs, and the file is left as it was
    f = tmp_path / "g.json"
    f.write_text(json.dumps(_data([_row("plain", "none", 6, 300)])))
    with pytest.raises(SystemExit, match="no finished runs"):
        lg.main(["--out", str(tmp_path), "--write", str(f), "--keep"])
    assert json.loads(f.read_text())["rows"][0]["reached"] == 300


def test_keep_rows_refuses_a_file_of_other_seeds():
    old = dict(_data([]), seeds=[2, 3])
    with pytest.raises(SystemExit, match=r"file's seeds is \[2, 3\]"):
        lg.keep_rows(dict(_data([]), seeds=[0, 1]), old)


def test_keep_rows_keeps_online_at_another_horizon_the_runs_lack():
    old = _data([_row("plain", "none", 6, 300)], online={"episodes": 256})
    old["online_h80"] = {"episodes": 256, "horizon": 80}
    new = _data([_row("plain", "none", 6, 333)])
    got = lg.keep_rows(new, old)
    assert got["online_h80"] == {"episodes": 256, "horizon": 80}
    new["online_h80"] = {"episodes": 32, "horizon": 80}
    assert lg.keep_rows(new, old)["online_h80"] == {"episodes": 32, "horizon": 80}


@pytest.mark.parametrize("limits, horizon, key", [
    (lg.LIMITS[0], lg.STUDY_HORIZON, "online"), (lg.LIMITS[1], lg.STUDY_HORIZON, "online_limited"),
    (lg.LIMITS[0], 80, "online_h80"), (lg.LIMITS[1], 80, "online_limited_h80")])
def test_online_key_names_the_horizon_only_when_not_the_study_one(limits, horizon, key):
    assert lg.online_key(limits, horizon) == key


def test_markdown_names_online_at_another_horizon():
    data = _data([dict(_row("plain", "none", 6, 300), reached_fraction=300 / 512,
                       diverged_fraction=0.0)])
    data["online_h80"] = {"episodes": 256, "reached": 250, "diverged": 1,
                          "reached_fraction": 250 / 256, "distinct_episodes": 256,
                          "horizon": 80}
    text = lg.markdown(data)
    assert "(no limits, horizon 80): 97.7 % reached, 1 of 256 diverged" in text


def test_online_runs_alone_update_a_kept_file(tmp_path, monkeypatch):
    # no library runs but online ones: with --keep the file's rows stay and online is added;
    # without an earlier file there is nothing to keep, and the missing runs are named
    on = {"episodes": 256, "reached": 256, "diverged": 0, "reached_fraction": 1.0,
          "distinct_episodes": 256, "_episodes": list(range(256))}
    monkeypatch.setattr(lg, "online_runs",
                        lambda out, links, schedule: {(lg.LIMITS[0], 80): ["run"]})
    monkeypatch.setattr(lg, "online", lambda dirs: dict(on, _episodes=list(on["_episodes"])))
    f = tmp_path / "g.json"
    row = dict(_row("plain", "none", 6, 300), reached_fraction=300 / 512, diverged_fraction=0.0)
    f.write_text(json.dumps(dict(_data([row]), seeds=[0, 1])))
    lg.main(["--out", str(tmp_path), "--write", str(f), "--keep"])
    got = json.loads(f.read_text())
    assert got["rows"][0]["reached"] == 300 and got["online_h80"]["reached_fraction"] == 1.0
    assert got["online_h80"]["horizon"] == 80 and "_episodes" not in got["online_h80"]
    with pytest.raises(SystemExit, match="no finished runs"):
        lg.main(["--out", str(tmp_path), "--write", str(tmp_path / "new.json"), "--keep"])


def test_without_limits_pairs_the_episodes_both_ran_on():
    inf = float("inf")
    # episodes 0-3 under the limit, 1-4 without: 1, 2, 3 shared; 2 lost to the limit
    limited = {"_times": {0: 1.0, 1: 3.0, 2: inf, 3: 8.0}}
    free = {"_times": {1: 2.0, 2: 1.5, 3: 2.0, 4: 9.0}}
    w = lg.without_limits(limited, free)
    assert w == {"episodes": 3, "reached_limited": 2, "reached_free": 3, "lost_to_limit": 1,
                 "gained_under_limit": 0, "time_ratio_median": 2.75}  # median of 1.5 and 4


def test_limited_online_carries_the_comparison_and_drops_its_times(tmp_path, monkeypatch):
    times = {(lg.LIMITS[0], 80): {0: 2.0, 1: 2.0}, (lg.LIMITS[1], 80): {0: 3.0, 1: float("nan")}}

    def fake_online(dirs):
        t = times[dirs[0]]
        reached = sum(v == v and v != float("inf") for v in t.values())
        return {"episodes": 2, "reached": reached, "diverged": 0,
                "reached_fraction": reached / 2, "distinct_episodes": 2,
                "_episodes": list(t), "_times": dict(t)}

    monkeypatch.setattr(lg, "online_runs", lambda out, links, schedule: {k: [k] for k in times})
    monkeypatch.setattr(lg, "online", fake_online)
    data = lg.table(tmp_path, schedule="wide", online_only=True)
    lim = data[lg.online_key(lg.LIMITS[1], 80)]
    assert lim["without_limits"] == {"episodes": 2, "reached_limited": 1, "reached_free": 2,
                                     "lost_to_limit": 1, "gained_under_limit": 0,
                                     "time_ratio_median": 1.5}
    assert "_times" not in lim and "_times" not in data[lg.online_key(lg.LIMITS[0], 80)]
    assert "without_limits" not in data[lg.online_key(lg.LIMITS[0], 80)]
    assert "1 reached without limits were missed under it" in lg.markdown(data)
