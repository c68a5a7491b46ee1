"""evaluate.write_timeseries builds its Arrow tables from the record's arrays, without a DataFrame: the file reads
back as the DataFrame path wrote it (types, float NaN as null, categories, pandas metadata), one row group per
(estimator, episode) block, with dictionaries only for the columns that are not floats."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from conftest import short_config

from uuvgrukf.config import ChannelConfig, EvaluateConfig, KalmanConfig, validate
from uuvgrukf.stages import evaluate


def test_the_file_is_what_from_pandas_of_each_block_gives(tmp_path):
    E, names = 3, ["kf", "imm"]
    cfg = short_config(
        30.0, kalman=replace(KalmanConfig(), imm_models=["kinematic"], imm_q=None),
        channel=replace(ChannelConfig(), loss_rate=0.4),
        evaluate=replace(EvaluateConfig(), episodes=E, estimators=names, progress=False),
    )
    validate(cfg)
    rec, names, n = evaluate.simulate(cfg, show_progress=False, save_episodes=2)
    path = tmp_path / "timeseries.parquet"
    evaluate.write_timeseries(path, [(0, n, rec)], names, 2)

    blocks = [evaluate.timeseries_table(rec, names, n, 2, batch_rows=np.array([s * n + e]))
              for s in range(len(names)) for e in range(2)]
    pq.write_table(pa.Table.from_pandas(pd.concat(blocks, ignore_index=True), preserve_index=False),
                   tmp_path / "want.parquet")  # the DataFrame path
    want, got = pq.read_table(tmp_path / "want.parquet"), pq.read_table(path)
    assert got.schema.equals(want.schema, check_metadata=True)  # the pandas metadata included
    assert got.equals(want)
    assert got["tau_surge"].null_count == got.num_rows  # plant=fl: NaN written as null, as pandas writes it
    assert got["imm_p_kinematic"].null_count > 0 and got["estimator"].type == want["estimator"].type

    meta = pq.ParquetFile(path).metadata
    assert meta.num_row_groups == len(names) * 2
    columns = meta.row_group(0)
    for i in range(columns.num_columns):
        c = columns.column(i)
        kind = got.schema.field(c.path_in_schema).type
        if not pa.types.is_boolean(kind):  # (booleans are never dictionary-encoded)
            assert ("RLE_DICTIONARY" in c.encodings) != pa.types.is_floating(kind), (c.path_in_schema, c.encodings)


def test_nothing_saved_is_an_empty_table_with_the_key_columns(tmp_path):
    path = tmp_path / "timeseries.parquet"
    evaluate.write_timeseries(path, [], ["kf"], 0)
    table = pd.read_parquet(path)
    assert table.empty and list(table.columns) == list(evaluate.TIMESERIES_KEYS)
