"""What the README's first command (``etc-marl compare --scenario di-formation-family``) imports: not torch (the
shipped learned policy runs on numpy) and not scipy.stats (1–3 s of a first run; the t quantiles come from
scipy.special), checked in a fresh interpreter."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
from scipy import stats

from etc_marl.analysis.evaluation import summarize, t_quantile
from etc_marl.analysis.family_compare import log_ratio_stats
from etc_marl.analysis.metrics import EpisodeRecord
from etc_marl.baselines.shipped import HERE
from etc_marl.scenario.families import family

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_RUN = """
import sys
from etc_marl.cli import main
main(sys.argv[1:])
heavy = sorted(m for m in sys.modules if m.split(".")[0] in ("torch", "stable_baselines3", "tensorboard")
               or m == "scipy.stats" or m.startswith("scipy.stats."))
print("HEAVY", heavy)
"""


def test_a_family_comparison_with_the_shipped_policy_imports_neither_torch_nor_scipy_stats(tmp_path):
    spec = family("di-formation-family").to_dict()
    spec["T"] = {"choice": [0.2, 0.3]}  # short missions: the point is what runs, not for how long
    spec["formation"] = {"polygon": {"N": [3, 4], "side": 2.0}}
    spec["name"] = "short-family"
    path = tmp_path / "short.json"
    path.write_text(json.dumps(spec))
    shipped = HERE / "di-formation-family-local.npz"
    argv = ["compare", "--scenario", str(path), "--draws", "2", "--out", str(tmp_path / "out")]
    argv += ["--policy-file", str(shipped)]  # every default policy, the learned one from the shipped file
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    done = subprocess.run(
        [sys.executable, "-c", _RUN, *argv], env=env, capture_output=True, text=True, check=False, cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "learned" in (tmp_path / "out" / "summary.csv").read_text()  # the learned policy did run
    assert "HEAVY []" in done.stdout, done.stdout[-2000:]


def test_t_quantile_is_scipy_stats_to_the_bit():
    for df in [*range(1, 200), 499, 1000, 49_999]:
        for q in (0.975, 0.5, 0.9):
            assert t_quantile(q, df).hex() == float(stats.t.ppf(q, df)).hex(), (q, df)


def test_the_intervals_use_the_t_quantile():
    rng = np.random.default_rng(3)
    x = rng.lognormal(size=7)
    ref = rng.lognormal(size=7)
    st = log_ratio_stats(x, ref, np.ones(7, dtype=bool))
    lr = np.log(x) - np.log(ref)
    half = float(stats.t.ppf(0.975, 6) * lr.std(ddof=1) / math.sqrt(7))
    assert st["hi"] == math.exp(float(lr.mean()) + half)
    recs = [
        EpisodeRecord(
            seed=s,
            messages=10 + s,
            r_com=0.1 * s,
            r_com_excl_t0=0.1 * s,
            P_T=1.0 + s,
            P_tail=2.0 + s,
            eps0_T=0.0,
            episode_return=math.nan,
            diverged=False,
        )
        for s in range(5)
    ]
    p = np.array([r.P_T for r in recs])
    assert summarize(recs, "x", None, "s").ci95["P_T"] == float(stats.t.ppf(0.975, 4) * p.std(ddof=1) / math.sqrt(5))
