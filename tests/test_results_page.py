"""The results page's machinery (``docs/results_page.py``): its blocks as data, splicing them into the
page, and where the committed tuned configs come from."""

from __future__ import annotations

import pytest
from results_page import TUNED_CONFIGS, Block, replace_block, tuned_section

from analysis.experiments import choose_settings, tuning_table


@pytest.mark.parametrize("folder", sorted(TUNED_CONFIGS))
def test_the_tuned_configs_are_what_the_chosen_trials_of_the_committed_studies_trained(folder):
    from sb3_stitch.config import CONFIG_DIR, load_config_file

    tuned = TUNED_CONFIGS[folder]
    studies = tuned.study_paths()
    assert [records.name for _, records in studies] == list(tuned.studies)
    for _, records in studies:  # equal effort: 4 trials for every agent in every study
        assert tuning_table(records).groupby("agent")["setting"].count().eq(4).all()
    chosen = choose_settings(studies)
    assert (sorted(path.stem for path in (CONFIG_DIR / "cpu" / folder).glob("*.yml"))
            == sorted(chosen["agent"]))
    for row in chosen.itertuples():
        committed = load_config_file(CONFIG_DIR / "cpu" / folder / f"{row.agent}.yml")["default"]
        _, trained = tuned_section(row.spec, row.agent, row.setting)
        assert {**trained, "n_timesteps": tuned.timesteps} == committed, row.agent



def test_a_tuned_section_is_what_the_trial_trained_with_its_overrides_and_target():
    from sb3_stitch.config import CONFIG_DIR

    spec = CONFIG_DIR / "sweeps" / "tuning_few_to_many.yml"
    conf, section = tuned_section(spec, "clearning_mc", "lr1e-3_templr3e-4")
    assert conf == CONFIG_DIR / "compare" / "clearning.yml"
    assert section["target"] == "mc" and section["learning_rate"] == 0.001
    assert section["policy_kwargs"]["temperature_lr"] == 0.0003  # a nested override, key by key
    assert section["policy_kwargs"]["encoding"] == "onehot"  # the rest of policy_kwargs kept
    assert section["n_timesteps"] == 300_000  # the study's budget until the caller sets the experiment's
    for agent, setting in (("crl", "lr1e-2_dot"), ("crl_td", "lr1e-3_l2"), ("crl", "lr1e-3_tau0.05")):
        with pytest.raises(ValueError, match="has no trial of agent"):
            tuned_section(spec, agent, setting)



def test_blocks_are_replaced_between_their_markers_only():
    text = ("intro\n<!-- results:a -->\nold\n<!-- /results:a -->\nmiddle\n"
            "<!-- results:b -->\n<!-- /results:b -->\n")
    updated = replace_block(replace_block(text, "a", "new table\n"), "b", "other")
    assert updated == ("intro\n<!-- results:a -->\nnew table\n<!-- /results:a -->\nmiddle\n"
                       "<!-- results:b -->\nother\n<!-- /results:b -->\n")
    assert replace_block(updated, "a", "new table") == updated  # rebuilding twice changes nothing
    with pytest.raises(ValueError, match="no '<!-- results:c -->'"):
        replace_block(text, "c", "x")


def test_a_block_reads_its_sweeps_records_or_every_study_of_a_tuned_folder(tmp_path):
    for path in ("sweep/crl/task/default", "sweep/crl/task/dot", "sweep/gcdqn_td/task/default"):
        (tmp_path / path).mkdir(parents=True)
    assert Block("experiment", "sweep", "*/task/default").roots(tmp_path) == [
        tmp_path / "sweep/crl/task/default", tmp_path / "sweep/gcdqn_td/task/default"]
    assert Block("tuning", "sweep").roots(tmp_path) == [tmp_path / "sweep"]
    assert Block("tuning", "missing").roots(tmp_path) == []
    first, second = TUNED_CONFIGS["tuned_quarters"].studies
    (tmp_path / first).mkdir()
    assert Block("choice", tuned="tuned_quarters").roots(tmp_path) == []  # not until every study is there
    (tmp_path / second).mkdir()
    assert Block("choice", tuned="tuned_quarters").roots(tmp_path) == [tmp_path / first, tmp_path / second]
    for bad in ({}, {"sweep": "sweep", "tuned": "tuned"}, {"tuned": "tuned", "records": "*"}):
        with pytest.raises(ValueError, match="one sweep's records or one tuned folder's studies"):
            Block("tuning", **bad)
