"""``mdpkit lab`` and :func:`mdpkit.lab.run_lab` (src/mdpkit/lab/, src/mdpkit/commands/lab.py).

The quick run itself is the session fixture ``quick_run`` (tests/lab/conftest.py).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mdpkit.cli import main
from mdpkit.errors import ValidationError
from mdpkit.lab import SECTION_IDS, run_lab

HANDOUT_IDS = (
    "1.1",
    "1.2",
    "1.3",
    "1.4",
    "2.1",
    "2.2",
    "2.3",
    "3.1",
    "3.2",
    "3.3",
    "3.4",
    "4.1",
    "4.2",
)
WORLDS = ("deterministic", "stochastic", "hard_obstacle", "soft_obstacle")


def without_timings(obj: Any) -> Any:
    """``obj`` without the entries whose key ends in ``seconds`` or is ``load``, recursively."""
    if isinstance(obj, dict):
        return {
            k: without_timings(v)
            for k, v in obj.items()
            if not k.endswith("seconds") and k != "load"
        }
    if isinstance(obj, list):
        return [without_timings(v) for v in obj]
    return obj


def numbers(run, section: str) -> dict[str, Any]:
    return run.results["sections"][section]["numbers"]


class _Refs(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.refs: list[str] = []
        self.tags: list[str] = []
        self.images: list[dict[str, str | None]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        d = dict(attrs)
        self.refs += [v for k, v in attrs if k in ("src", "href") and v is not None]
        if tag == "img":
            self.images.append(d)


def test_every_assignment_is_a_section():
    assert SECTION_IDS == HANDOUT_IDS


def test_cli_prints_one_line_per_assignment(quick_run):
    assert quick_run.status == 0
    lines = quick_run.stdout.splitlines()
    assert len(lines) == len(HANDOUT_IDS) + 1
    for k, (line, sid) in enumerate(zip(lines, HANDOUT_IDS, strict=False), start=1):
        assert re.fullmatch(rf"\[\s*{k}/13\] {re.escape(sid)} .+: done in \d+\.\d s", line), line
    assert lines[-1].startswith(f"Report: {quick_run.out / 'index.html'}")


def test_every_section_in_both_formats(quick_run):
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    page = (quick_run.out / "index.html").read_text(encoding="utf-8")
    assert list(quick_run.results["sections"]) == list(HANDOUT_IDS)
    for sid in HANDOUT_IDS:
        title = quick_run.results["sections"][sid]["title"]
        assert f"\n## {sid} {title}\n" in md
        anchor = "s" + sid.replace(".", "-")
        assert f'<section id="{anchor}">' in page
        assert f'href="#{anchor}"' in page


def test_every_figure_is_a_png_that_exists(quick_run):
    figures = []
    for sid, section in quick_run.results["sections"].items():
        assert section["figures"], f"section {sid} has no figure"
        figures += section["figures"]
    assert len(set(figures)) == len(figures)
    for name in figures:
        path = quick_run.out / name
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000, name
    assert sorted(p.name for p in quick_run.out.glob("*.png")) == sorted(figures)
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert sorted(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)) == sorted(figures)


def test_html_is_self_contained(quick_run):
    page = (quick_run.out / "index.html").read_text(encoding="utf-8")
    parser = _Refs()
    parser.feed(page)
    for ref in parser.refs:
        if ref.startswith("#"):
            assert f'id="{ref[1:]}"' in page, ref
        else:
            assert "/" not in ref and (quick_run.out / ref).is_file(), ref
    assert not re.search(r"https?://", page)
    assert "script" not in parser.tags and "link" not in parser.tags
    assert "@import" not in page and "url(" not in page
    assert parser.images and all(
        i.get("alt") and i.get("width") and i.get("height") for i in parser.images
    )


def test_planners_agree(quick_run):
    vi, pi, ev = numbers(quick_run, "2.2"), numbers(quick_run, "2.3"), numbers(quick_run, "2.1")
    for w in WORLDS:
        a, b = vi["worlds"][w], pi["worlds"][w]
        assert np.max(np.abs(np.subtract(a["V"], b["V"]))) <= 1e-6
        assert a["policy"] == b["policy"] and b["same_policy_as_vi"]
        assert a["V_error"] <= 1e-8 and a["converged"] and b["converged"]
        opt = ev["worlds"][w]["optimal"]
        assert np.max(np.abs(np.subtract(opt["V_exact"], b["V"]))) <= 1e-6
        assert opt["own_action_greedy"] and opt["greedy_actions_optimal"]
        for key in ("random", "optimal"):
            assert ev["worlds"][w][key]["max_diff"] <= 1e-7


def test_models(quick_run):
    m = numbers(quick_run, "1.1")
    assert (m["n_states"], m["n_actions"], m["max_row_sum_error"]) == (16, 5, 0.0)
    assert m["policy"][15] == 4 and m["goal_noop"]
    assert m["other_rewards"]["goal_at_4"]["policy"][3] == 4
    w = numbers(quick_run, "1.2")["worlds"]
    assert [w[n]["n_states"] for n in WORLDS[1:]] == [16, 15, 16]
    assert all(w[n]["max_row_sum_error"] <= 1e-12 for n in WORLDS[1:])
    assert w["soft_obstacle"]["states_heading_into_puddle"] == []
    seq = numbers(quick_run, "1.3")
    assert seq["task"]["n_states"] == 32 and seq["task"]["goals"] == [10, 16]
    scal = seq["scaling"]
    assert scal["n_states"] == [16 * k for k in scal["lengths"]]


def test_pomdp_table(quick_run):
    p = numbers(quick_run, "1.4")
    rules = p["rules"]
    assert rules["mls"]["mean"] < rules["mdp"]["mean"]
    # the same episodes cut short: reaching the goal within H steps can only grow with H
    horizons = sorted(int(h) for h in p["success_by_horizon"])
    for key in ("mdp", "mls", "qmdp", "pbvi"):
        rates = [p["success_by_horizon"][str(h)][key] for h in horizons]
        assert rates == sorted(rates), key
        assert rates[-1] == rules[key]["success_rate"]
    assert p["qmdp_same_returns_as_mls"] == (p["qmdp_check"]["actions_differ"] == 0)


def test_pomdp_success_table_has_a_column_where_controllers_differ(quick_run):
    p = numbers(quick_run, "1.4")
    differ = [h for h, rates in p["success_by_horizon"].items() if len(set(rates.values())) > 1]
    assert differ and sorted(map(int, differ)) == p["horizons_where_success_differs"]
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert "| controller | within " in md


def test_qmdp_never_strictly_prefers_another_action_on_the_lab_pomdp(quick_run):
    check = numbers(quick_run, "1.4")["qmdp_check"]
    assert check["beliefs"] >= 100 * 50
    assert check["qmdp_strictly_prefers_other"] == 0 and check["actions_differ"] == 0
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert "strictly prefers an action other than MLS's at 0 of them" in md


def test_mls_fails_where_the_sensor_cannot_tell_the_rows_apart(quick_run):
    v = numbers(quick_run, "1.4")["variant"]
    assert v["mls_stuck_in_puddle"]
    assert v["rules"]["mls"]["success_rate"] < 0.6 <= 0.95 <= v["rules"]["qmdp"]["success_rate"]
    assert v["rules"]["mls"]["mean"] < v["rules"]["qmdp"]["mean"] - 5
    assert v["trace_states"][-1] == 10 and v["trace_actions"][-1] == 4  # NoOp in the puddle


def _within_bounds(check: dict[str, Any]) -> None:
    assert check["within_bound"] and check["max_gap"] <= check["gap_bound"] + 1e-9
    assert check["value_loss"] <= check["gap_bound"] / (1 - 0.95) + 1e-9


def test_learned_policies_match_by_value(quick_run):
    for w in WORLDS:
        _within_bounds(numbers(quick_run, "3.1")["worlds"][w]["optimal"])
        q = numbers(quick_run, "3.2")["worlds"][w]
        for k in (1, 2):
            _within_bounds(q[f"run_{k}"])
        assert q["V_max_diff"] <= q["run_1"]["V_error"] + q["run_2"]["V_error"] + 1e-9
        for entry in numbers(quick_run, "3.3")["worlds"][w]["lambdas"].values():
            for run in entry["runs"]:
                _within_bounds(run)
        r = numbers(quick_run, "3.4")["worlds"][w]
        _within_bounds(r)
        assert r["max_row_sum_error"] <= 1e-9
    assert numbers(quick_run, "3.4")["worlds"]["deterministic"]["final_error"] < 1e-9
    assert numbers(quick_run, "3.2")["worlds"]["deterministic"]["differ_only_where_tied"]


def test_irl_policies_match_off_the_goal(quick_run):
    lp, ml = numbers(quick_run, "4.1")["worlds"], numbers(quick_run, "4.2")["worlds"]
    for w in WORLDS:
        assert lp[w]["original_explained"] and lp[w]["status"] == 0
        if w != "soft_obstacle":
            assert lp[w]["no_states_off_goal"] == []
        assert ml[w]["goal_action"] == "NoOp" and ml[w]["most_demonstrated"]
        assert all(g < 1 for g in ml[w]["eta_gaps_of_no_states"])
    assert lp["deterministic"]["goal_action"] == "S"
    assert set(lp["deterministic"]["goal_tied_actions"]) == {"S", "E", "NoOp"}
    assert all(lp[w]["goal_action"] == "NoOp" for w in WORLDS[1:])


def test_same_seed_same_numbers(quick_run, tmp_path):
    report = run_lab(tmp_path / "again", quick=True, seed=0)
    again = json.loads(report.results_json.read_text(encoding="utf-8"))
    assert without_timings(again) == without_timings(quick_run.results)


def test_another_seed_other_samples(quick_run, tmp_path):
    report = run_lab(tmp_path / "seed1", quick=True, seed=1, only=["3.2"])
    other = report.results()["sections"]["3.2"]["numbers"]["worlds"]["stochastic"]["run_1"]
    assert other["Q"] != numbers(quick_run, "3.2")["worlds"]["stochastic"]["run_1"]["Q"]


def test_only_some_sections(tmp_path):
    report = run_lab(tmp_path, quick=True, only=["2.2", "1.1"])
    assert [s.id for s in report.sections] == ["1.1", "2.2"]
    assert report.section("2.2").figures == ("fig-2-2-convergence.png", "fig-2-2-policies.png")
    page = report.index_html.read_text(encoding="utf-8")
    assert 'id="s1-1"' in page and 'id="s3-1"' not in page


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"seed": 1.5}, "seed must be an integer >= 0"),
        ({"only": ["9.9"]}, "unknown assignment '9.9'"),
        ({"only": []}, "unknown assignment"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, match):
    with pytest.raises(ValidationError, match=match):
        run_lab(tmp_path, quick=True, **kwargs)


def test_out_must_not_be_a_file(tmp_path, capsys):
    target = tmp_path / "report.txt"
    target.write_text("keep me")
    with pytest.raises(ValidationError, match="exists and is not a folder"):
        run_lab(target, quick=True)
    assert main(["lab", "--out", str(target), "--quick"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "is not a folder" in err
    assert target.read_text() == "keep me"


def test_progress_bars_on_a_terminal(tmp_path, monkeypatch):
    import mdpkit.commands.lab as command

    bars: list[tuple[float, str]] = []

    @contextlib.contextmanager
    def fake_progress(total, description):
        ticks = []
        yield ticks.append
        bars.append((total, description))
        assert sum(ticks) == total

    monkeypatch.setattr(command, "is_terminal", lambda: True)
    monkeypatch.setattr(command, "progress", fake_progress)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["lab", "--out", str(tmp_path), "--quick", "--only", "1.1,2.3"]) == 0
    assert [d for _, d in bars] == [
        "[1/2] 1.1 Markov decision problems",
        "[2/2] 2.3 Policy iteration",
    ]
    assert len(buf.getvalue().splitlines()) == 3


def test_files_get_the_usual_permissions(quick_run):
    mask = os.umask(0)
    os.umask(mask)
    for path in Path(quick_run.out).iterdir():
        assert not path.name.endswith(".tmp")
        assert path.stat().st_mode & 0o777 == 0o666 & ~mask, path.name


def test_ml_irl_errors_fall_with_more_demonstrations(quick_run):
    sweep = numbers(quick_run, "4.2")["sweep"]
    ks = sweep["demos_per_state"]
    assert ks == sorted(ks) and sweep["seeds"] >= 3
    for w in WORLDS:
        errors = np.asarray(sweep["errors"][w])
        assert errors.shape == (sweep["seeds"], len(ks))
        assert errors[:, -1].mean() <= errors[:, 0].mean()
    hard = np.asarray(sweep["errors"]["hard_obstacle"]).mean(axis=0)
    assert hard[0] > 0 and hard[-1] == 0
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert "no number of demonstrations" not in md


def test_ml_irl_reward_per_action_at_the_goal(quick_run):
    for w, e in numbers(quick_run, "4.2")["worlds"].items():
        r = np.asarray(e["goal_r_ml"])
        assert r[4] > 0 > r[:4].max(), w
        assert abs(e["goal_scaled_q_ml_noop"] - r[4]) < 1e-12
    assert "fig-4-2-per-action.png" in quick_run.results["sections"]["4.2"]["figures"]


def test_lp_irl_soft_obstacle_ties_are_zero_margins(quick_run):
    e = numbers(quick_run, "4.1")["worlds"]["soft_obstacle"]
    margins = np.asarray(e["margins"])
    pairs = {tuple(p) for p in e["zero_margin_pairs"]}
    assert {(9, 1), (5, 2)} <= pairs  # S at state 9, E at state 5
    for x, a in pairs:
        assert abs(margins[x - 1, a]) <= 1e-9
    assert 9 in e["no_states_off_goal"]


def test_same_method_similar_worlds_time_within_2x(quick_run):
    load = numbers(quick_run, "2.2")["load"]
    if load["load_average"] > load["cpus"]:
        pytest.skip(
            f"load average {load['load_average']:.1f} on {load['cpus']:g} CPUs during "
            "the timing: wall-clock ratios are noise on a machine this busy"
        )
    for sid, key in (
        ("2.2", "iteration_seconds"),
        ("2.3", "iteration_seconds"),
        ("2.3", "vi_iteration_seconds"),
    ):
        per = [numbers(quick_run, sid)["worlds"][w][key] for w in WORLDS]
        assert max(per) < 2 * min(per), (sid, key, per)
    vi22 = [numbers(quick_run, "2.2")["worlds"][w]["seconds"] for w in WORLDS]
    vi23 = [numbers(quick_run, "2.3")["worlds"][w]["vi_seconds"] for w in WORLDS]
    assert vi22 == vi23  # one measurement, shown in both tables


def test_obstacle_text_labels_match_the_figure(quick_run):
    from matplotlib.patches import Rectangle

    from mdpkit import plot, policy_iteration, worlds

    lab = numbers(quick_run, "1.2")["labels"]
    hard = worlds.lab("hard_obstacle")
    fig = plot.policy(hard, policy_iteration(hard).policy)
    ax = fig.axes[0]
    solid = [
        p
        for p in ax.patches
        if isinstance(p, Rectangle)
        and tuple(round(c, 4) for c in p.get_facecolor()[:3]) == (0.0667, 0.0667, 0.0667)
    ]
    ((col, row),) = [p.get_xy() for p in solid]
    below = [
        t.get_text()
        for t in ax.texts
        if int(t.get_position()[0]) == int(col) and int(t.get_position()[1]) == int(row) + 1
    ]
    assert below == [str(lab["below_obstacle"])]
    assert lab["solid_cell_16"] == 10 and lab["goal"] == 15
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert f"state {lab['below_obstacle']} is the free cell below the black one" in md
    assert "state 10 is solid" not in md
    assert "that world has no state 16" in md


def test_noise_text_reads_in_the_right_direction(quick_run):
    noise = numbers(quick_run, "1.2")["noise"]
    by_success = sorted(noise.values(), key=lambda e: -e["success"])
    v1 = [e["V"][0] for e in by_success]
    assert v1 == sorted(v1, reverse=True)
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    expected = ", ".join(
        f"{v:.4g} at success {e['success']:g}" for v, e in zip(v1, by_success, strict=True)
    )
    assert f"V*(1) = {expected}" in md


def test_rows_of_p_shown_for_corner_edge_interior(quick_run):
    rows = numbers(quick_run, "1.2")["p_rows"]
    for w in WORLDS[1:]:
        for kind in ("corner", "edge", "interior"):
            for act in ("N", "S", "E", "W", "NoOp"):
                text = rows[w][kind][act]
                total = sum(float(pair.split(": ")[1]) for pair in text.split(", "))
                assert abs(total - 1) < 1e-3, (w, kind, act, text)
    assert rows["stochastic"]["corner"]["N"] == "1: 0.8, 2: 0.1, 5: 0.1"
    assert rows["hard_obstacle"]["interior"]["E"].startswith("2: 0.06667, 5: 0.06667, 6: 0.8")
    assert numbers(quick_run, "1.1")["p_rows"]["deterministic"]["corner"]["S"] == "2: 1"


def test_every_world_has_a_policy_figure(quick_run):
    for sid in ("2.2", "2.3", "3.2", "3.4"):
        fig = numbers(quick_run, sid)["policy_figure"]
        assert fig["worlds"] == list(WORLDS), sid
        assert fig["file"] in quick_run.results["sections"][sid]["figures"]
        assert (quick_run.out / fig["file"]).is_file()


def test_td_lambda_over_seeds(quick_run):
    n = numbers(quick_run, "3.3")
    assert n["seeds"] >= 3
    for w in WORLDS:
        errs = np.asarray(n["worlds"][w]["optimal_errors"])
        assert errs.shape == (n["seeds"], len(n["lambdas"]))
        assert len({tuple(row) for row in errs}) == n["seeds"]  # the seeds differ
    det = np.asarray(n["worlds"]["deterministic"]["optimal_errors"])
    assert det[:, -1].max() < det[:, 0].min()  # noise-free returns: λ = 1 wins outright
    assert n["verdict"]["deterministic"]["best_beats_lambda0"]
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert "not a Monte-Carlo return" in md


def test_step_sizes_are_stated(quick_run):
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert "| learner | step size α(n) | n counts | actions |" in md
    assert "20 / (n + 19)" in md


def test_convergence_curves_said_to_coincide(quick_run):
    n = numbers(quick_run, "2.2")
    assert 1 <= n["curve_spread"] < 1.001
    md = (quick_run.out / "report.md").read_text(encoding="utf-8")
    assert "the curves draw a single line" in md
