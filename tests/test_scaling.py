"""Issue 29's critic-size tables and figures (``analysis.scaling``, ``analysis.plots``), on fabricated
records whose configs are a committed small-critic record's with the sweep's variants."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import yaml

from analysis import plots
from analysis.scaling import (critic_parameters, precision_check, scale_against_td_mc, scaling_table,
                              size_summary, sized_runs)
from sb3_stitch.common.run_state import COMPLETE, write_run_state
from sb3_stitch.experiment import build_model, request_from_config
from sb3_stitch.runs import write_config

TASK = "few_to_many-g4-b3-m1"
TEMPLATES = Path(__file__).resolve().parents[1] / "docs" / "results" / "few_to_many_cpu"
MIDDLE = {"arch": "residual", "width": 256, "n_blocks": 1, "block_depth": 4}  # between the presets
SIZES = {"default": "small", "middle": MIDDLE, "big": "big", "check_fp32": "big", "check_bf16": "big"}


def template(algo: str) -> dict[str, Any]:
    """The config of a committed small-critic record of ``algo`` (seed 0)."""
    return yaml.safe_load((TEMPLATES / algo / TASK / "default" / "seed_0" / "config.yml").read_text())


def sized_record(root: Path, algo: str, variant: str, seed: int, train: float, test: float) -> Path:
    """A record of ``algo`` whose critic is the variant's (:data:`SIZES`), with one final evaluation."""
    config = copy.deepcopy(template(algo))
    kwargs = config["hyperparams"]["policy_kwargs"]
    kwargs["net_arch"] = SIZES[variant]
    kwargs["precision"] = "fp32" if variant in ("default", "check_fp32") else "bf16"
    config.update(variant=variant, seed=seed, critic=SIZES[variant])
    run_dir = root / algo / TASK / variant / f"seed_{seed}"
    run_dir.mkdir(parents=True)
    write_config(run_dir, config)
    pd.DataFrame([{"timesteps": 100, "split": split, "metric": "success", "value": value}
                  for split, value in (("train", train), ("test", test), ("gap", train - test))]
                 ).to_csv(run_dir / "evaluations.csv", index=False)
    write_run_state(run_dir, COMPLETE, 100, 100)
    return run_dir


def test_the_critic_parameters_are_what_its_optimizer_trains_whatever_the_precision():
    config = template("gcdqn_td")
    model = build_model(request_from_config(config), "cpu")
    # DQN's critic, without its target copy (not trained) or the temperature (another optimizer's).
    assert critic_parameters(config) == sum(p.numel() for p in model.policy.critic.parameters())
    bf16 = copy.deepcopy(config)
    bf16["hyperparams"]["policy_kwargs"]["precision"] = "bf16"
    assert critic_parameters(bf16) == critic_parameters(config)
    big = copy.deepcopy(config)
    big["hyperparams"]["policy_kwargs"]["net_arch"] = "big"
    assert critic_parameters(big) > 10 * critic_parameters(config)


@pytest.fixture(scope="module")
def sizes(tmp_path_factory) -> Path:
    """CRL with three sizes (test success rising with size) and C-learning TD with two, 3 seeds each."""
    root = tmp_path_factory.mktemp("scaling")
    for seed in range(3):
        for variant, test in (("default", 0.2), ("middle", 0.4), ("big", 0.6)):
            sized_record(root, "crl", variant, seed, train=0.8, test=test + 0.01 * seed)
        for variant, test in (("default", 0.5), ("big", 0.3)):
            sized_record(root, "clearning_td", variant, seed, train=0.9, test=test)
    return root


def test_the_scaling_table_reads_small_to_big_with_parameter_counts(sizes):
    summary = size_summary(sized_runs(sizes), reps=200)
    table = scaling_table(summary)
    assert list(table.columns) == ["task", "algo", "critic", "parameters", "train", "test", "gap", "n_seeds"]
    crl = table[table["algo"] == "crl"]
    assert crl["critic"].tolist() == ["small", "middle", "big"]  # by parameter count
    assert crl["parameters"].is_monotonic_increasing and crl["parameters"].nunique() == 3
    assert crl["test"].tolist()[2].startswith("0.610 [")  # the IQM of 0.60, 0.61, 0.62
    assert (table["n_seeds"] == 3).all()
    learner = table[table["algo"] == "clearning_td"].set_index("critic")
    assert learner.loc["big", "gap"].startswith("0.600 [")
    assert learner.loc["small", "gap"].startswith("0.400 [")


def test_the_scaling_table_gives_the_median_hours_a_run_cost_where_its_records_kept_it(tmp_path):
    for seed, wall_s in enumerate((3600.0, 7200.0, 9000.0)):
        run_dir = sized_record(tmp_path, "crl", "big", seed, train=0.9, test=0.8)
        (run_dir / "record.json").write_text(json.dumps({"training": {"wall_s": wall_s, "attempts": 1}}))
    sized_record(tmp_path, "crl", "default", 0, train=0.9, test=0.7)  # a record from before the cost
    runs = sized_runs(tmp_path)
    table = scaling_table(size_summary(runs, reps=50), hours=runs).set_index("critic")
    assert table.loc["big", "hours per run"] == pytest.approx(2.0)
    assert pd.isna(table.loc["small", "hours per run"])
    assert "hours per run" not in scaling_table(size_summary(runs, reps=50)).columns


def test_seeds_of_one_size_with_different_critics_are_refused(tmp_path):
    sized_record(tmp_path, "crl", "middle", 0, 0.5, 0.5)
    run_dir = sized_record(tmp_path, "crl", "middle", 1, 0.5, 0.5)
    config = yaml.safe_load((run_dir / "config.yml").read_text())
    config["hyperparams"]["policy_kwargs"]["net_arch"] = {**MIDDLE, "width": 128}
    write_config(run_dir, config)
    with pytest.raises(ValueError, match="size 'middle' have critics of 2 different parameter counts"):
        size_summary(sized_runs(tmp_path), reps=50)


def test_the_figures_place_each_agent_at_its_sizes_iqms(sizes):
    summary = size_summary(sized_runs(sizes), reps=200)
    fig = plots.plot_small_vs_big(summary)
    test_panel = fig.axes[0]
    (line,) = [bars.lines[0] for bars in test_panel.containers if bars.get_label() == "crl"]
    assert line.get_xdata()[0] == pytest.approx(0.21) and line.get_ydata()[0] == pytest.approx(0.61)
    assert any(line.get_label() == plots.IDENTITY_LABEL for line in test_panel.lines)
    curve = plots.plot_capacity_curve(summary)
    assert [ax.get_title() for ax in curve.axes[:1]] == ["crl"]  # only CRL has three sizes
    (test_line,) = [bars.lines[0] for bars in curve.axes[0].containers if bars.get_label() == "test"]
    crl = summary[(summary["algo"] == "crl") & (summary["split"] == "test")]
    assert list(test_line.get_xdata()) == crl["parameters"].tolist()
    with pytest.raises(ValueError, match="4 critic sizes or more"):
        plots.plot_capacity_curve(summary, min_sizes=4)
    with pytest.raises(ValueError, match="both the 'small' and the 'huge' critic"):
        plots.plot_small_vs_big(summary, big="huge")


def test_scale_is_set_against_td_vs_mc_on_the_same_scale(tmp_path):
    """DQN: the big critic shrinks both agents' gap by 0.4, TD and MC differ by 0.1 at either size."""
    for seed in range(4):
        for variant, gap in (("default", 0.6), ("big", 0.2)):
            for algo, offset in (("gcdqn_td", 0.0), ("gcdqn_mc", 0.1)):
                test = 0.95 - gap - offset + 0.01 * seed
                sized_record(tmp_path, algo, variant, seed, train=0.95, test=test)
    sized_record(tmp_path, "crl", "big", 0, train=0.9, test=0.5)  # no small CRL: no row for it
    effects = scale_against_td_mc(sized_runs(tmp_path), reps=200)
    gap = effects[effects["split"] == "gap"].set_index(["comparison", "subject", "critic"])
    assert sorted(gap.index) == [("TD - MC", "DQN", "big"), ("TD - MC", "DQN", "small"),
                                 ("big - small", "gcdqn_mc", ""), ("big - small", "gcdqn_td", "")]
    assert gap.loc[("big - small", "gcdqn_td", ""), "difference"] == pytest.approx(-0.4)
    assert gap.loc[("TD - MC", "DQN", "small"), "difference"] == pytest.approx(-0.1)
    assert (gap["ci_low"] <= gap["difference"]).all() and (gap["difference"] <= gap["ci_high"]).all()
    assert (gap["n_seeds"] == "4 / 4").all()
    test = effects[effects["split"] == "test"].set_index(["comparison", "subject", "critic"])
    assert test.loc[("big - small", "gcdqn_mc", ""), "difference"] == pytest.approx(0.4)
    assert effects["split"].tolist()[:4] == ["test"] * 4  # splits in the order asked


def test_the_precision_check_compares_the_difference_with_the_spread_between_seeds(tmp_path):
    for seed, (fp32, bf16) in enumerate(((0.50, 0.55), (0.60, 0.62))):
        sized_record(tmp_path, "crl", "check_fp32", seed, train=0.9, test=fp32)
        sized_record(tmp_path, "crl", "check_bf16", seed, train=0.9, test=bf16)
    table = precision_check(tmp_path).set_index("split")
    test = table.loc["test"]
    assert test["fp32 seed 0"] == 0.5 and test["bf16 seed 1"] == 0.62
    assert test["difference"] == pytest.approx(0.035) and test["seed noise"] == pytest.approx(0.1)
    assert bool(test["within seed noise"])
    # Train success is identical on every seed: any difference would be beyond the (zero) noise.
    assert table.loc["train", "seed noise"] == 0 and bool(table.loc["train", "within seed noise"])
    sized_record(tmp_path / "apart", "crl", "check_fp32", 0, train=0.9, test=0.2)
    sized_record(tmp_path / "apart", "crl", "check_fp32", 1, train=0.9, test=0.3)
    sized_record(tmp_path / "apart", "crl", "check_bf16", 0, train=0.9, test=0.7)
    sized_record(tmp_path / "apart", "crl", "check_bf16", 1, train=0.9, test=0.75)
    assert not precision_check(tmp_path / "apart").set_index("split").loc["test", "within seed noise"]
    sized_record(tmp_path / "apart", "crl", "big", 0, train=0.9, test=0.7)
    with pytest.raises(ValueError, match=r"reads the variants .* only, got \['big'\]"):
        precision_check(tmp_path / "apart")
