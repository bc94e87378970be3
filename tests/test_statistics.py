"""The summary's statistics against scipy, on synthetic curves (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from tactile_bench.statistics import bootstrap_ci, paired_wilcoxon_p, sample_std
from tactile_bench.summary import AVERAGE, Curves, markdown_table, summarise

CONTACTS = 150


def synthetic_curves(n_runs: int, offsets_mm: dict[str, float], objects=("arch", "block"), seed: int = 0) -> Curves:
    """Curves of agents whose RMSE is a common per-run level plus an agent offset plus noise."""
    rng = np.random.default_rng(seed)
    rmse, on, times, ms, xy, runs = {}, {}, {}, {}, {}, {}
    for obj in objects:
        level = rng.uniform(2.0, 4.0, size=(n_runs, 1))
        decay = np.linspace(8.0, 1.0, CONTACTS + 1)[None, :]
        for agent, offset in offsets_mm.items():
            key = (obj, agent)
            rmse[key] = decay * level / 3.0 + offset + rng.normal(0.0, 0.05, size=(n_runs, CONTACTS + 1))
            on[key] = rng.integers(0, 2, size=(n_runs, CONTACTS))
            times[key] = np.cumsum(np.ones((n_runs, CONTACTS)), axis=1)
            ms[key] = np.ones((n_runs, CONTACTS))
            xy[key] = [np.zeros((CONTACTS, 2))] * n_runs
            runs[key] = np.arange(n_runs)
    return Curves(rmse, on, times, ms, xy, list(objects), list(offsets_mm), runs)


def test_sample_std_is_ddof_one_and_undefined_for_one_run() -> None:
    values = np.array([1.0, 2.0, 4.0])
    assert sample_std(values) == pytest.approx(np.std(values, ddof=1))
    assert sample_std(np.array([3.0])) is None


def test_bootstrap_ci_is_scipys_bca_interval_and_repeats() -> None:
    values = np.random.default_rng(3).normal(2.0, 0.5, size=10)
    expected = stats.bootstrap(
        (values,), np.mean, confidence_level=0.95, n_resamples=9999, method="BCa", random_state=np.random.default_rng(0)
    ).confidence_interval
    assert bootstrap_ci(values) == pytest.approx((expected.low, expected.high))
    assert bootstrap_ci(values) == bootstrap_ci(values)
    low, high = bootstrap_ci(values)
    assert low < values.mean() < high
    assert bootstrap_ci(np.array([1.0])) is None
    assert bootstrap_ci(np.array([2.0, 2.0, 2.0])) == (2.0, 2.0)


def test_paired_wilcoxon_is_scipys_two_sided_test() -> None:
    rng = np.random.default_rng(1)
    reference = rng.normal(2.0, 0.3, size=12)
    values = reference + rng.normal(0.2, 0.1, size=12)
    assert paired_wilcoxon_p(values, reference) == pytest.approx(stats.wilcoxon(values, reference).pvalue)
    assert paired_wilcoxon_p(reference, reference) == 1.0
    assert paired_wilcoxon_p(values[:1], reference[:1]) is None
    with pytest.raises(ValueError, match="same shape"):
        paired_wilcoxon_p(values, reference[:5])


def test_summary_reports_std_ci_and_p_values_paired_by_seed() -> None:
    curves = synthetic_curves(10, {"gpc": 0.0, "random": 1.0, "twin": 0.0})
    summary = summarise(curves, target_rmse_mm=3.0, reference="gpc")
    assert summary["reference_agent"] == "gpc"
    arch = summary["objects"]["arch"]
    for n in (25, 50, 100, 150):
        column = curves.rmse_mm[("arch", "random")][:, n]
        assert arch["random"][f"rmse_at_{n}_std"] == pytest.approx(np.std(column, ddof=1))
        assert arch["random"][f"rmse_at_{n}_ci95"] == pytest.approx(list(bootstrap_ci(column)))
        expected = stats.wilcoxon(column, curves.rmse_mm[("arch", "gpc")][:, n]).pvalue
        assert arch["random"][f"rmse_at_{n}_p_vs_reference"] == pytest.approx(expected)
        assert arch["random"][f"rmse_at_{n}_pairs"] == 10
        assert f"rmse_at_{n}_p_vs_reference" not in arch["gpc"]
    # 1 mm worse in every run: the smallest p 10 pairs can give; a twin is not told apart
    assert arch["random"]["rmse_at_150_p_vs_reference"] < 0.01
    assert arch["twin"]["rmse_at_150_p_vs_reference"] > 0.05
    # the average row pairs (object, run): 20 pairs
    average = summary["objects"][AVERAGE]["random"]
    assert average["rmse_at_150_pairs"] == 20
    pooled = np.concatenate([curves.rmse_mm[(o, "random")][:, 150] for o in ("arch", "block")])
    pooled_ref = np.concatenate([curves.rmse_mm[(o, "gpc")][:, 150] for o in ("arch", "block")])
    assert average["rmse_at_150_p_vs_reference"] == pytest.approx(stats.wilcoxon(pooled, pooled_ref).pvalue)


def test_pairs_are_matched_by_run_index_not_position() -> None:
    curves = synthetic_curves(6, {"gpc": 0.0, "random": 0.5}, objects=("arch",))
    # drop run 2 of random: the remaining runs must meet the reference's runs of the same index
    key = ("arch", "random")
    keep = curves.run_ids[key] != 2
    curves.rmse_mm[key] = curves.rmse_mm[key][keep]
    curves.run_ids[key] = curves.run_ids[key][keep]
    summary = summarise(curves, target_rmse_mm=3.0, reference="gpc")
    reference = curves.rmse_mm[("arch", "gpc")][keep, 150]
    expected = stats.wilcoxon(curves.rmse_mm[key][:, 150], reference).pvalue
    assert summary["objects"]["arch"]["random"]["rmse_at_150_p_vs_reference"] == pytest.approx(expected)
    assert summary["objects"]["arch"]["random"]["rmse_at_150_pairs"] == 5


def test_one_run_prints_na_not_zero_spread() -> None:
    curves = synthetic_curves(1, {"gpc": 0.0, "random": 1.0}, objects=("arch",))
    summary = summarise(curves, target_rmse_mm=3.0, reference="gpc")
    stats_random = summary["objects"]["arch"]["random"]
    assert stats_random["rmse_at_50_std"] is None and stats_random["rmse_at_50_ci95"] is None
    assert stats_random["rmse_at_50_p_vs_reference"] is None
    table = markdown_table(summary)
    assert "± 0.00" not in table
    assert "± n/a" in table and "| n/a |" in table


def test_an_unknown_reference_is_refused() -> None:
    curves = synthetic_curves(3, {"gpc": 0.0, "random": 1.0}, objects=("arch",))
    with pytest.raises(ValueError, match="reference agent 'gpr' has no complete runs"):
        summarise(curves, target_rmse_mm=3.0, reference="gpr")


def test_without_a_reference_there_are_no_p_values() -> None:
    curves = synthetic_curves(3, {"gpc": 0.0, "random": 1.0}, objects=("arch",))
    summary = summarise(curves, target_rmse_mm=3.0)
    assert not any(key.endswith("p_vs_reference") for key in summary["objects"]["arch"]["random"])
    assert "p vs" not in markdown_table(summary)


def test_mesh_objects_are_named_by_their_file_stem() -> None:
    curves = synthetic_curves(2, {"gpc": 0.0}, objects=("meshes/mug.obj", "arch", "a/cup.stl", "b/cup.stl"))
    summary = summarise(curves, target_rmse_mm=3.0)
    assert list(summary["objects"]) == ["mug", "arch", "a/cup.stl", "b/cup.stl", AVERAGE]
    assert summary["object_specs"]["mug"] == "meshes/mug.obj"


def test_the_average_rows_p_value_pairs_the_runs_its_mean_is_made_of() -> None:
    curves = synthetic_curves(6, {"gpc": 0.0, "random": 0.5})
    # run 4 of random on block failed: the average row's mean drops run 4, and so must its test
    key = ("block", "random")
    keep = curves.run_ids[key] != 4
    curves.rmse_mm[key], curves.run_ids[key] = curves.rmse_mm[key][keep], curves.run_ids[key][keep]
    average = summarise(curves, target_rmse_mm=3.0, reference="gpc")["objects"][AVERAGE]["random"]
    assert average["runs"] == 5 and average["rmse_at_150_pairs"] == 10
