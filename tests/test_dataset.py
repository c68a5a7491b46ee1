"""The leader dataset: exact Parquet round trip, metadata, and clear errors on bad files."""

from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from conftest import short_config

from uuvgrukf.config import GenerateConfig, PathsConfig
from uuvgrukf.dataset import COLUMNS, SCHEMA_VERSION, read_dataset
from uuvgrukf.errors import UserError
from uuvgrukf.stages.generate import assign_splits, draw_episodes, run_generate


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    path = tmp_path_factory.mktemp("ds") / "leader.parquet"
    cfg = replace(short_config(30.0), generate=replace(GenerateConfig(), episodes=5),
                  paths=PathsConfig(dataset=str(path)))
    run_generate(cfg)
    return cfg, path


def test_round_trip_is_exact_and_metadata_present(generated):
    cfg, path = generated
    ds = read_dataset(path)
    assert list(ds.frame.columns) == COLUMNS
    T = cfg.scenario.n_steps
    assert len(ds.frame) == 5 * T
    t, X = ds.states(0)
    np.testing.assert_array_equal(t, np.arange(T) * cfg.scenario.dt)
    assert X.shape == (T, 10)
    again = read_dataset(path)
    assert again.content_hash == ds.content_hash
    assert ds.meta["schema_version"] == SCHEMA_VERSION and ds.meta["units"]["x"] == "m"
    assert yaml.safe_load(ds.meta["config"])["generate"]["episodes"] == 5
    eps = ds.episodes.set_index("episode")
    drawn = draw_episodes(cfg)
    np.testing.assert_array_equal(eps["radius"].to_numpy(), drawn.radius)  # the episode table is exact
    assert eps.loc[0, "split"] == "test" and eps.loc[0, "radius"] == cfg.scenario.radius
    schema = pq.read_schema(path)
    assert str(schema.field("episode").type) == "int32" and "dictionary" in str(schema.field("split").type)


def test_same_seed_same_file_contents(generated, tmp_path):
    cfg, path = generated
    other = tmp_path / "again.parquet"
    run_generate(replace(cfg, paths=PathsConfig(dataset=str(other))))
    assert read_dataset(other).frame.equals(read_dataset(path).frame)


def test_truncated_file_is_a_clear_error(generated, tmp_path):
    _, path = generated
    bad = tmp_path / "cut.parquet"
    bad.write_bytes(path.read_bytes()[:2000])
    with pytest.raises(UserError, match="truncated or corrupt"):
        read_dataset(bad)


def test_missing_column_and_missing_file(generated, tmp_path):
    _, path = generated
    table = pq.read_table(path)
    cut = tmp_path / "cols.parquet"
    pq.write_table(table.drop(["psi_dot"]), cut)
    with pytest.raises(UserError, match="missing columns: psi_dot"):
        read_dataset(cut)
    with pytest.raises(UserError, match="uuvgrukf generate"):
        read_dataset(tmp_path / "nope.parquet")


def test_splits_keep_episode_zero_for_test_and_fill_train_and_val():
    s = assign_splits(10, [0.7, 0.15, 0.15], seed=0)
    assert s[0] == "test" and s.count("train") >= 1 and s.count("val") >= 1 and len(s) == 10
    assert assign_splits(1, [0.7, 0.15, 0.15], 0) == ["test"]
