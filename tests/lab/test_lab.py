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

HANDOUT_IDS = ("1.1", "1.2", "1.3", "1.4", "2.1", "2.2", "2.3",
               "3.1", "3.2", "3.3", "3.4", "4.1", "4.2")
WORLDS = ("deterministic", "stochastic", "hard_obstacle", "soft_obstacle")


def without_timings(obj: Any) -> Any:
    """``obj`` with every entry whose key ends in ``seconds`` removed, recursively."""
    if isinstance(obj, dict):
        return {k: without_timings(v) for k, v in obj.items() if not k.endswith("seconds")}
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
    assert parser.images and all(i.get("alt") and i.get("width") and i.get("height")
                                 for i in parser.images)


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
    for key in ("mls", "qmdp", "mdp"):
        assert 0 <= rules[key]["success_rate"] <= 1 and rules[key]["std"] >= 0
    assert rules["mls"]["mean"] < rules["mdp"]["mean"]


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
        for entry in numbers(quick_run, "3.3")["worlds"][w].values():
            _within_bounds(entry["optimal"])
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
    assert report.section("2.2").figures == ("fig-2-2-convergence.png",)
    page = report.index_html.read_text(encoding="utf-8")
    assert 'id="s1-1"' in page and 'id="s3-1"' not in page


@pytest.mark.parametrize("kwargs, match", [
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"seed": 1.5}, "seed must be an integer >= 0"),
    ({"only": ["9.9"]}, "unknown assignment '9.9'"),
    ({"only": []}, "unknown assignment"),
])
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
    assert [d for _, d in bars] == ["[1/2] 1.1 Markov decision problems",
                                    "[2/2] 2.3 Policy iteration"]
    assert len(buf.getvalue().splitlines()) == 3


def test_files_get_the_usual_permissions(quick_run):
    mask = os.umask(0)
    os.umask(mask)
    for path in Path(quick_run.out).iterdir():
        assert not path.name.endswith(".tmp")
        assert path.stat().st_mode & 0o777 == 0o666 & ~mask, path.name
