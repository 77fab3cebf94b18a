"""The claims report (drake_tactile.claims) on hand-made metrics dicts: a passing and a
failing case per claim, and the 'not measured' / 'not applicable' verdicts."""

import json

import pytest

from drake_tactile.claims import THRESHOLDS, VERDICTS, evaluate_claims
from drake_tactile.claims_report import write_claims

BALL = (0.9, 0.95, 1.0)
LINES = (0.45, 0.55, 0.65)


def _trial(strategy, trajectory, trial=0, **figures):
    r = {"strategy": strategy, "trajectory": trajectory, "trial": trial, "mass_nmse": None,
         "mass_nmse_first2000": None, "mass_nmse_last2000": None, "ee_tracking_rmse_m": 1e-4,
         "ee_tracking_rmse_last2000_m": 1e-4}
    r.update(figures)
    return r


def _ball(dyn=(1e-3, 1.2e-3, 1.1e-3), tac=(1e-4, 1.01e-4, 1.02e-4), est_rmse=2e-4, pid_rmse=8e-3,
          fixed_rmse=4.6e-3, strategies=("dynamics", "tactile", "pid_low_gain", "fixed_mass")):
    trials = []
    for tr in BALL:
        for k in range(len(dyn)):
            if "dynamics" in strategies:
                trials.append(_trial("dynamics", tr, k, mass_nmse=dyn[k], ee_tracking_rmse_m=est_rmse))
        for k in range(len(tac)):
            if "tactile" in strategies:
                trials.append(_trial("tactile", tr, k, mass_nmse=tac[k], ee_tracking_rmse_m=est_rmse))
        if "pid_low_gain" in strategies:
            trials.append(_trial("pid_low_gain", tr, ee_tracking_rmse_m=pid_rmse))
        if "fixed_mass" in strategies:
            trials.append(_trial("fixed_mass", tr, ee_tracking_rmse_m=fixed_rmse))
    return {"task": "ball", "trials": trials}


def _dumbbell(first=1e-3, last=0.5, direct_last=(1e-4, 1e-4, 1e-4), dyn_last=(5e-4, 1.2e-4, 4e-4),
              strategies=("dynamics", "tactile", "direct"), structured_last=(1e-5, 2e-5, 3e-5)):
    trials = []
    for i, tr in enumerate(LINES):
        for s in ("dynamics", "tactile"):
            if s in strategies:
                trials.append(_trial(s, tr, mass_nmse=first, mass_nmse_first2000=first, mass_nmse_last2000=last,
                                     ee_tracking_rmse_last2000_m=dyn_last[i]))
        if "direct" in strategies:
            trials.append(_trial("direct", tr, ee_tracking_rmse_last2000_m=direct_last[i]))
        if "direct_structured" in strategies:
            trials.append(_trial("direct_structured", tr, ee_tracking_rmse_last2000_m=structured_last[i]))
    return {"task": "dumbbell", "trials": trials}


def _verdicts(metrics):
    return {e["id"]: e["verdict"] for e in evaluate_claims(metrics)["claims"]}


def _claim(metrics, cid):
    return next(e for e in evaluate_claims(metrics)["claims"] if e["id"] == cid)


def test_ball_passing_run():
    v = _verdicts(_ball())
    assert v == {"C1": "pass", "C2": "pass", "C3": "pass", "C4": "not applicable", "C5": "not applicable",
                 "C6": "not measured", "C5s": "not applicable", "C6s": "not measured", "C7": "not applicable",
                 "C7s": "not applicable"}


def test_c1_fails_on_one_inaccurate_trial_and_needs_both_pathways():
    assert _verdicts(_ball(dyn=(1e-3, 0.02, 1e-3)))["C1"] == "fail"
    assert _verdicts(_ball(strategies=("dynamics", "pid_low_gain", "fixed_mass")))["C1"] == "not measured"
    e = _claim(_ball(), "C1")
    assert e["measured"]["dynamics"]["0.95"] == {"max": 1.2e-3, "mean": pytest.approx(1.1e-3), "trials": 3}


def test_c2_spread_by_hand():
    e = _claim(_ball(), "C2")
    # tactile (1.02 - 1.00) / 1.01 over dynamics (1.2 - 1.0) / 1.1
    assert e["measured"]["1"]["ratio_tactile_over_dynamics"] == pytest.approx((0.02 / 1.01) / (0.2 / 1.1))
    assert e["verdict"] == "pass"
    swapped = _ball(dyn=(1e-4, 1.01e-4, 1.02e-4), tac=(1e-3, 1.2e-3, 1.1e-3))
    assert _claim(swapped, "C2")["verdict"] == "fail"
    assert _verdicts(_ball(dyn=(1e-3, 1.2e-3), tac=(1e-4, 1.1e-4)))["C2"] == "not measured"  # 2 trials


def test_c3_tracking_pid_and_wrong_mass():
    assert _verdicts(_ball(est_rmse=2e-3))["C3"] == "fail"  # the estimates do not track within 1 mm
    assert _verdicts(_ball(pid_rmse=3e-3))["C3"] == "fail"  # low-gain PID does not fail
    e = _claim(_ball(fixed_rmse=5e-4), "C3")  # 2.5x the estimate: not impaired enough
    assert e["verdict"] == "fail" and e["measured"]["fixed_mass_over_worse_estimate"]["0.9"] == pytest.approx(2.5)
    assert _claim(_ball(), "C3")["measured"]["fixed_mass_over_worse_estimate"]["1"] == pytest.approx(23.0)
    assert _verdicts(_ball(strategies=("dynamics", "tactile", "pid_low_gain")))["C3"] == "not measured"


def test_dumbbell_passing_run():
    v = _verdicts(_dumbbell())
    assert v == {"C1": "not applicable", "C2": "not applicable", "C3": "not applicable", "C4": "pass",
                 "C5": "pass", "C6": "not measured", "C5s": "not measured", "C6s": "not measured",
                 "C7": "not applicable", "C7s": "not applicable"}


def test_c4_late_failure():
    e = _claim(_dumbbell(), "C4")
    assert e["measured"]["tactile"]["0.55"]["ratio"] == pytest.approx(500.0)
    # Accurate early and late (the excited-data runs: 1.7e-3 / 9.5e-4): the claim fails.
    assert _verdicts(_dumbbell(first=1.7e-3, last=9.5e-4))["C4"] == "fail"
    # Late worse but still accurate: fails too (the estimate has not failed).
    assert _verdicts(_dumbbell(first=1e-4, last=5e-3))["C4"] == "fail"
    assert _verdicts(_dumbbell(strategies=("dynamics", "direct")))["C4"] == "not measured"


def test_c5_direct_against_dynamics():
    readme = _dumbbell(direct_last=(7.7e-3, 16e-3, 1.2e-3), dyn_last=(0.53e-3, 0.12e-3, 0.43e-3))
    e = _claim(readme, "C5")
    assert e["verdict"] == "fail"
    assert e["measured"]["direct_over_dynamics"]["0.65"] == pytest.approx(1.2 / 0.43)
    assert _verdicts(_dumbbell(strategies=("dynamics", "tactile")))["C5"] == "not measured"


def test_c5s_asks_the_same_of_the_structured_map():
    run = _dumbbell(direct_last=(7.7e-3, 16e-3, 1.2e-3), strategies=("dynamics", "tactile", "direct",
                                                                        "direct_structured"))
    v = _verdicts(run)
    assert v["C5"] == "fail" and v["C5s"] == "pass"
    e = _claim(run, "C5s")
    assert e["measured"]["direct_structured_over_dynamics"]["0.55"] == pytest.approx(2e-5 / 1.2e-4)
    worse = _dumbbell(structured_last=(1e-5, 2e-4, 3e-5), strategies=("dynamics", "direct_structured"))
    assert _claim(worse, "C5s")["verdict"] == "fail" and "0.55" in _claim(worse, "C5s")["reason"]


def _pushed(metrics, direct_push, oracle_push, strategies=("direct", "oracle")):
    push = {"force_N": [0.0, 2.0, 0.0], "start_s": 2.0, "duration_s": 0.5}
    for s, v in (("direct", direct_push), ("oracle", oracle_push)):
        if s in strategies:
            metrics["trials"].append(_trial(s, 0.55, disturbance=push, ee_tracking_rmse_push_m=v,
                                            ee_tracking_rmse_last2000_m=1.0))
    return metrics


def test_c6_needs_push_data_and_compares_with_the_oracle():
    assert _claim(_dumbbell(), "C6")["reason"] == "no external-push trials in this run"
    passing = _pushed(_dumbbell(), 2e-4, 1e-3)
    e = _claim(passing, "C6")
    assert e["verdict"] == "pass" and e["measured"]["pushes"][0]["direct_over_oracle"] == pytest.approx(0.2)
    # the push trials do not count for C5 (their last-2000 RMSE of 1 m would fail it)
    assert _verdicts(passing)["C5"] == "pass"
    assert _verdicts(_pushed(_dumbbell(), 8e-4, 1e-3))["C6"] == "fail"
    assert _verdicts(_pushed(_dumbbell(), 2e-4, 1e-3, strategies=("direct",)))["C6"] == "not measured"
    # a disturbance given for the whole run applies to every trial without one of its own
    run = {"task": "ball", "disturbance": {"force_N": [1, 0, 0]},
           "trials": [_trial("direct", 0.9, ee_tracking_rmse_push_m=1e-4),
                      _trial("oracle", 0.9, ee_tracking_rmse_push_m=1e-3)]}
    v = _verdicts(run)
    assert v["C6"] == "pass" and v["C1"] == "not measured"


def test_thresholds_are_documented_and_used():
    for name, t in THRESHOLDS.items():
        assert t.rationale and t.value > 0, name
    used = set()
    for metrics in (_ball(), _dumbbell(), _pushed(_dumbbell(), 2e-4, 1e-3), _moving()):
        for e in evaluate_claims(metrics)["claims"]:
            assert e["verdict"] in VERDICTS
            used |= set(e["thresholds"])
            for name, t in e["thresholds"].items():
                assert t["value"] == THRESHOLDS[name].value
    assert used == set(THRESHOLDS)


def test_write_claims(tmp_path):
    (tmp_path / "metrics.json").write_text(json.dumps(_ball(fixed_rmse=5e-4)))
    report = write_claims(tmp_path)
    assert json.loads((tmp_path / "claims.json").read_text()) == report
    md = (tmp_path / "claims.md").read_text()
    assert "| C3 | fail |" in md and "| C1 | pass |" in md and "| C6 | not measured |" in md
    with pytest.raises(FileNotFoundError):
        write_claims(tmp_path / "nowhere")
    with pytest.raises(ValueError):
        evaluate_claims({"trials": []})


def _claims_table():
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "experiments" / "claims_table.py"
    spec = importlib.util.spec_from_file_location("claims_table", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_claims_table_rewrites_only_the_readme_block(tmp_path, capsys):
    from drake_tactile.trials import summarize

    table = _claims_table()
    for name, metrics in (("ball", _ball()), ("dumbbell", _dumbbell())):
        metrics["summary"] = summarize(metrics["trials"])
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(json.dumps(metrics))
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\nbefore\n{table.BEGIN}\nold text\n{table.END}\nafter\n")
    dirs = [str(tmp_path / "ball"), str(tmp_path / "dumbbell")]
    assert table.main(dirs + ["--write-readme", "--readme", str(readme)]) == 0
    out = capsys.readouterr().out
    text = readme.read_text()
    assert text.startswith("# x\nbefore\n") and text.endswith(f"{table.END}\nafter\n") and "old text" not in text
    assert out in text
    assert "| C1: both pathways infer the ball's mass | ball: **pass**" in out
    assert "dumbbell: **pass**" in out and "| C6: the direct map copes with external forces | " \
        "ball: **not measured** (no external-push trials in this run)<br>dumbbell: **not measured**" in out
    # the ball figures: fixed mass 4.6 mm on every eight, tactile nMSE 1.0e-04 (mean of 1, 1.01, 1.02 e-4)
    assert "| fixed_mass | 4.6 / 4.6 / 4.6 |" in out and "| tactile | 0.2 / 0.2 / 0.2 | 1.0e-04 / 1.0e-04 / 1.0e-04 |" in out
    readme.write_text("no markers\n")
    assert table.main(dirs + ["--write-readme", "--readme", str(readme)]) == 2
    assert readme.read_text() == "no markers\n"


def test_claims_table_puts_the_other_runs_tables_on_their_page(tmp_path, capsys):
    from drake_tactile.trials import summarize

    table = _claims_table()
    for name, metrics in (("ball", _ball()), ("ball_realistic", _ball())):
        metrics["summary"] = summarize(metrics["trials"])
        (tmp_path / name).mkdir()
        (tmp_path / name / "metrics.json").write_text(json.dumps(metrics))
    readme, page = tmp_path / "README.md", tmp_path / "results.md"
    readme.write_text(f"{table.BEGIN}\n{table.END}\n")
    page.write_text(f"# page\n{table.TABLES_BEGIN}\nold\n{table.TABLES_END}\nend\n")
    args = [str(tmp_path / "ball"), "--realistic", str(tmp_path / "ball_realistic"), "--write-readme",
            "--readme", str(readme)]
    assert table.main(args + ["--tables-page", str(page)]) == 0
    capsys.readouterr()
    text, other = readme.read_text(), page.read_text()
    # the claims and the ideal run's figures in the README; the realistic run's on the page
    assert "| claim | ideal sensing | realistic sensing |" in text and "(`" + str(tmp_path / "ball") + "`)" in text
    assert "ball_realistic`)" not in text and "ball_realistic`)" in other and "| claim |" not in other
    assert other.startswith("# page\n") and other.endswith(f"{table.TABLES_END}\nend\n") and "old" not in other
    # a page without its markers: exit 2 and neither file touched
    page.write_text("no markers\n")
    assert table.main(args + ["--tables-page", str(page)]) == 2
    assert readme.read_text() == text and page.read_text() == "no markers\n"
    assert table.main(args[:3] + ["--tables-page", str(page)]) == 2  # --tables-page without --write-readme


def test_c6_from_push_sweep_cells():
    from drake_tactile.claims_report import pushed_trials, with_pushes

    def cell(seed, force, direct, oracle, task="dumbbell"):
        d = {"force_N": force, "start_s": 1.0, "duration_s": 0.5}
        return {"cell_id": f"c{seed}{force}", "seed": seed, "config": f"task: {task}\nsensing:\n  model: ideal\n",
                "trials": [_trial("direct", 0.65, disturbance=d, ee_tracking_rmse_push_m=direct),
                           _trial("oracle", 0.65, disturbance=d, ee_tracking_rmse_push_m=oracle)]}

    # the zero push of a sweep is a reference, not a push: left out
    cells = [cell(0, [0, 0, 0], 1.0, 1.0), cell(0, [0, 0, -0.3], 1e-4, 1e-3), cell(1, [0, 0, -0.3], 3e-4, 1e-3)]
    assert [r["seed"] for r in pushed_trials(cells)] == [0, 0, 1, 1]
    run = with_pushes(_dumbbell(), cells)
    e = _claim(run, "C6")
    # mean over the seeds: direct (1e-4 + 3e-4) / 2 over the oracle's 1e-3
    assert e["verdict"] == "pass" and e["measured"]["pushes"][0]["direct_over_oracle"] == pytest.approx(0.2)
    assert _verdicts(run)["C5"] == _verdicts(_dumbbell())["C5"]
    with pytest.raises(ValueError, match="task 'ball'"):
        with_pushes(_dumbbell(), [cell(0, [0, 0, -0.3], 1e-4, 1e-3, task="ball")])


def _moving(single=(2e-3, 1.5e-3, 1.3e-3), structured=4e-4, direct=5e-4, inertial=1e-4):
    """A task whose mass distribution moves (task_info flag): last-2000 hand RMSE per strategy."""
    trials = []
    for tr in BALL:
        for s, v in zip(("dynamics", "tactile", "fused"), single):
            trials.append(_trial(s, tr, ee_tracking_rmse_last2000_m=v))
        trials.append(_trial("direct_structured", tr, ee_tracking_rmse_last2000_m=structured))
        trials.append(_trial("direct", tr, ee_tracking_rmse_last2000_m=direct))
        trials.append(_trial("inertial", tr, ee_tracking_rmse_last2000_m=inertial))
    return {"task": "a_moving_one", "task_info": {"distribution": True}, "trials": trials}


def test_c7_single_mass_inference_fails_by_the_ratio_where_touch_and_inertial_track():
    v = _verdicts(_moving())
    assert (v["C7"], v["C7s"]) == ("fail", "pass")  # fused is 1.3 / 0.5 = 2.6x direct, 3.25x the structured map
    e = _claim(_moving(), "C7s")
    assert e["measured"]["single_mass_over_direct_structured"]["fused"]["0.95"] == pytest.approx(1.3e-3 / 4e-4)
    assert "fused only 2.60x direct" in _claim(_moving(), "C7")["reason"]
    # the touch map beyond the tracking bound, or inertial: fails however the ratios are
    assert _verdicts(_moving(single=(9e-3, 9e-3, 9e-3), structured=1.2e-3))["C7s"] == "fail"
    assert _verdicts(_moving(inertial=2e-3))["C7s"] == "fail"
    # the paper's tasks: not applicable
    assert _verdicts(_ball())["C7"] == "not applicable"
    lacking = _moving()
    lacking["trials"] = [r for r in lacking["trials"] if r["strategy"] != "inertial"]
    assert _verdicts(lacking)["C7s"] == "not measured"


def test_compare_verdicts_sets_two_blocks_side_by_side(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    tool = Path(__file__).resolve().parent.parent / "experiments" / "compare_verdicts.py"
    head = "| claim | ideal sensing | realistic sensing |\n| --- | --- | --- |\n"
    old = tmp_path / "old.md"
    old.write_text("intro\n<!-- results:begin -->\n" + head +
                   "| C1: both | ball: **pass** (why) | ball: **fail** (why) |\n"
                   "| C6: pushes | ball: **fail** (a)<br>dumbbell: **not measured** (b) | |\n<!-- results:end -->\n")
    new = tmp_path / "new.md"
    new.write_text("<!-- results:begin -->\n" + head +
                   "| C1: both | ball: **pass** (other why) | ball: **fail** (x) |\n"
                   "| C6: pushes | ball: **fail** (a)<br>dumbbell: **pass** (b) | |\n"
                   "| C7: moving | sliding_weight: **fail** (c) | sliding_weight: **fail** (d) |\n<!-- results:end -->\n")
    r = subprocess.run([sys.executable, str(tool), str(old), str(new), "--labels", "before,after"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    rows = r.stdout.strip().splitlines()
    assert rows[0] == "| claim | before | after | changed |"
    assert rows[2] == "| C1 | ball pass / ball fail | ball pass / ball fail | no |"  # the reasons do not count
    assert rows[3] == "| C6 | ball fail; dumbbell not measured / - | ball fail; dumbbell pass / - | yes |"
    assert rows[4] == "| C7 | (not in it) | sliding_weight fail / sliding_weight fail | new claim |"
    # a task the second block adds is not a change of the verdicts both have
    added = tmp_path / "added.md"
    added.write_text(old.read_text().replace("dumbbell: **not measured** (b)",
                                             "dumbbell: **not measured** (b)<br>sliding_weight: **not measured** (c)"))
    r = subprocess.run([sys.executable, str(tool), str(old), str(added)], capture_output=True, text=True)
    assert r.stdout.strip().splitlines()[3].endswith("| no (new: sliding_weight) |")
    bad = subprocess.run([sys.executable, str(tool), str(old), str(tmp_path / "none.md")], capture_output=True, text=True)
    assert bad.returncode == 2 and "no such file" in bad.stderr and "Traceback" not in bad.stderr
