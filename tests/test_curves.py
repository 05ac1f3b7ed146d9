"""baselines.curves on synthetic learning-curve CSVs, and scripts/plot_learning_curves.py run as a subprocess."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _cli import run_cli

from baselines.curves import aggregate, final_table, plot_learning_curves, read_curve, read_curves

SCRIPT = "scripts/plot_learning_curves.py"


def _write(folder: Path, name: str, rows: list[tuple[float, float]]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["timesteps,J_mean,J_std,episodes"] + [f"{t},{j!r},{0.1 * j!r},5" for t, j in rows]
    path = folder / name
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def models(tmp_path) -> Path:
    """A models folder: PendulumVSA-v0 with 3 SAC seeds and 1 PPO seed, Brachiation-v0 with 2 PPO seeds."""
    c = tmp_path / "curves"
    _write(c, "PendulumVSA-v0_sac_seed0.csv", [(0, 100.0), (1000, 50.0), (2000, 10.0)])
    _write(c, "PendulumVSA-v0_sac_seed1.csv", [(0, 200.0), (1000, 30.0), (2000, 20.0)])
    _write(c, "PendulumVSA-v0_sac_seed2.csv", [(2000, 30.0), (0, 300.0), (1000, 40.0)])  # rows out of order
    _write(c, "PendulumVSA-v0_ppo_seed0.csv", [(0, 1000.0), (4000, 100.0)])
    _write(c, "Brachiation-v0_ppo_seed3.csv", [(0, 9000.0), (4000, 7000.0)])
    _write(c, "Brachiation-v0_ppo_seed1.csv", [(0, 8000.0), (4000, 5000.0)])
    (c / "notes.txt").write_text("ignored")
    _write(c, "README_draft.csv", [(0, 1.0)])  # no _<algo>_seed<k>: ignored
    return tmp_path


def test_read_curves_groups_sorts_and_selects(models):
    curves = read_curves(models)
    assert list(curves) == [("Brachiation-v0", "ppo"), ("PendulumVSA-v0", "ppo"), ("PendulumVSA-v0", "sac")]
    assert [s for s, _, _ in curves[("PendulumVSA-v0", "sac")]] == [0, 1, 2]
    assert [s for s, _, _ in curves[("Brachiation-v0", "ppo")]] == [1, 3]
    seed, t, j = curves[("PendulumVSA-v0", "sac")][2]
    np.testing.assert_array_equal(t, [0, 1000, 2000])  # sorted by timesteps
    np.testing.assert_array_equal(j, [300, 40, 30])
    assert read_curves(models / "curves").keys() == curves.keys()  # the curves folder itself works too
    assert list(read_curves(models, env_id="vsa_envs/PendulumVSA-v0")) == [("PendulumVSA-v0", "ppo"),
                                                                           ("PendulumVSA-v0", "sac")]  # fmt: skip
    assert list(read_curves(models, env_id="PendulumVSA-v0", algo="SAC")) == [("PendulumVSA-v0", "sac")]
    assert list(read_curves(models, algo=["ppo"])) == [("Brachiation-v0", "ppo"), ("PendulumVSA-v0", "ppo")]
    assert read_curves(models / "nothing") == {}


def test_aggregate_by_hand(models):
    t, mean, lo, hi = aggregate(read_curves(models)[("PendulumVSA-v0", "sac")])
    np.testing.assert_array_equal(t, [0, 1000, 2000])
    np.testing.assert_allclose(mean, [200.0, 40.0, 20.0])
    np.testing.assert_array_equal(lo, [100.0, 30.0, 10.0])
    np.testing.assert_array_equal(hi, [300.0, 50.0, 30.0])


def test_aggregate_one_seed_has_no_spread(models):
    (one,) = read_curves(models)[("PendulumVSA-v0", "ppo")]
    t, mean, lo, hi = aggregate([one])
    np.testing.assert_array_equal(t, [0, 4000])
    np.testing.assert_array_equal(mean, [1000.0, 100.0])
    np.testing.assert_array_equal(lo, mean)
    np.testing.assert_array_equal(hi, mean)


def test_aggregate_unequal_grids_union_within_the_common_range():
    a = (0, np.array([0.0, 100.0, 200.0, 300.0]), np.array([10.0, 8.0, 6.0, 4.0]))
    b = (1, np.array([0.0, 150.0, 250.0]), np.array([20.0, 14.0, 10.0]))  # shorter run, other budgets
    t, mean, lo, hi = aggregate([a, b])
    np.testing.assert_array_equal(t, [0, 100, 150, 200, 250])  # the union, up to the shorter run's end
    ya = np.array([10.0, 8.0, 7.0, 6.0, 5.0])  # a, interpolated at 150 and 250
    yb = np.array([20.0, 16.0, 14.0, 12.0, 10.0])  # b, interpolated at 100 and 200
    np.testing.assert_allclose(mean, (ya + yb) / 2)
    np.testing.assert_allclose(lo, ya)
    np.testing.assert_allclose(hi, yb)
    late = (2, np.array([100.0, 200.0]), np.array([1.0, 2.0]))  # starts later: the grid starts there too
    t, mean, _, _ = aggregate([a, late])
    np.testing.assert_array_equal(t, [100, 200])
    np.testing.assert_allclose(mean, [4.5, 4.0])
    with pytest.raises(ValueError, match="overlap"):
        aggregate([a, (3, np.array([400.0, 500.0]), np.array([1.0, 1.0]))])
    with pytest.raises(ValueError):
        aggregate([])


def test_read_curve_drops_nonfinite_and_checks_columns(tmp_path):
    p = _write(tmp_path, "X-v0_sac_seed0.csv", [(0, 5.0), (10, float("nan")), (20, 1.0)])
    t, j = read_curve(p)
    np.testing.assert_array_equal(t, [0, 20])
    (tmp_path / "bad.csv").write_text("steps,cost\n0,1\n")
    with pytest.raises(ValueError, match="columns"):
        read_curve(tmp_path / "bad.csv")


def test_final_table(models):
    rows = {(r["env"], r["algo"]): r for r in final_table(read_curves(models))}
    sac = rows[("PendulumVSA-v0", "sac")]
    assert (sac["seeds"], sac["seed_ids"], sac["timesteps"]) == (3, [0, 1, 2], 2000)
    assert (sac["final_J_mean"], sac["final_J_min"], sac["final_J_max"]) == (20.0, 10.0, 30.0)
    ppo = rows[("PendulumVSA-v0", "ppo")]
    assert (ppo["seeds"], ppo["final_J_mean"], ppo["final_J_min"], ppo["final_J_max"]) == (1, 100.0, 100.0, 100.0)


def test_plot_learning_curves(models, tmp_path):
    pytest.importorskip("matplotlib")
    out = plot_learning_curves(models, tmp_path / "figs" / "learning_curves.png")
    assert out.is_file() and out.stat().st_size > 10_000
    with pytest.raises(FileNotFoundError):
        plot_learning_curves(tmp_path / "empty", tmp_path / "x.png")


def test_script_prints_table_and_writes_figure(models, tmp_path):
    """The script run as a user runs it (a subprocess: tests never import ``scripts``)."""
    pytest.importorskip("matplotlib")
    res = run_cli(SCRIPT, "--models", str(models), "--out", str(tmp_path / "figs"), "--json", str(tmp_path / "r.json"))
    assert res.returncode == 0, res.stderr
    line = next(s for s in res.stdout.splitlines() if s.startswith("PendulumVSA-v0") and " sac " in s)
    assert line.split() == ["PendulumVSA-v0", "sac", "3", "2000", "20.00", "10.00", "30.00"]
    assert (tmp_path / "figs" / "learning_curves.png").is_file()
    assert (tmp_path / "r.json").is_file()
    assert run_cli(SCRIPT, "--models", str(tmp_path / "none"), "--no-figures").returncode == 1


def _long_run(folder: Path, env: str, algo: str, seed: int, rows: list[tuple[int, float, float, float]]) -> None:
    import json

    run = folder / f"{env.split('/')[-1]}_{algo}_seed{seed}"
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"env": env, "algo": algo, "seed": seed}))
    lines = ["timesteps,J_mean,J_std,success,reached,episodes"]
    lines += [f"{t},{j!r},0.0,{ok!r},{r!r},10" for t, j, ok, r in rows]
    (run / "curve.csv").write_text("\n".join(lines) + "\n")


def test_long_runs_are_read_per_env_and_seed_and_plotted(tmp_path):
    """``read_long_runs``: baselines.long_run's folders grouped by (env, algo), sorted by seed and by steps;
    ``plot_long_runs`` writes the figure; a folder without runs raises."""
    from baselines.curves import plot_long_runs, read_long_runs

    lr = tmp_path / "long_runs"
    _long_run(lr, "vsa_envs/HopperVSA-v0", "ppo", 1, [(200, 30.0, 0.1, 0.5), (0, 40.0, 0.0, 0.1)])
    _long_run(lr, "vsa_envs/HopperVSA-v0", "ppo", 0, [(0, 45.0, 0.0, 0.1), (100, 35.0, 0.0, 0.3)])
    _long_run(lr, "vsa_envs/Brachiation-v0", "ppo", 4, [(0, 1e4, 0.0, 0.0)])
    (lr / "README.md").write_text("not a run")
    runs = read_long_runs(lr)
    assert list(runs) == [("Brachiation-v0", "ppo"), ("HopperVSA-v0", "ppo")]
    (s0, t0, j0, ok0, r0), (s1, t1, j1, ok1, r1) = runs[("HopperVSA-v0", "ppo")]
    assert (s0, s1) == (0, 1)
    np.testing.assert_array_equal(t1, [0, 200])
    np.testing.assert_array_equal(j1, [40.0, 30.0])
    np.testing.assert_array_equal(ok1, [0.0, 0.1])
    np.testing.assert_array_equal(r1, [0.1, 0.5])
    out = plot_long_runs(lr, tmp_path / "figs" / "long_runs.png", runs=runs)
    assert out.is_file() and out.stat().st_size > 0
    with pytest.raises(FileNotFoundError):
        plot_long_runs(tmp_path / "none", tmp_path / "x.png")
