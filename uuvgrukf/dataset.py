"""The leader dataset (DESIGN §7): Parquet long format, one row per (episode, step), with its schema check."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from uuvgrukf import __version__
from uuvgrukf.errors import UserError
from uuvgrukf.io import atomic_path, decode_meta, encode_meta
from uuvgrukf.state import NU, STATE, UNITS

SCHEMA_VERSION = 2  # 2: the family column
DATASET_KIND = "leader-dataset"
COLUMNS = ["episode", "split", "family", "t", *STATE, *NU]
SPLITS = ("train", "val", "test")


def arrow_schema() -> pa.Schema:
    fields = [
        pa.field("episode", pa.int32()),
        pa.field("split", pa.dictionary(pa.int8(), pa.string())),
        pa.field("family", pa.dictionary(pa.int8(), pa.string())),
        pa.field("t", pa.float64()),
    ]
    fields += [pa.field(c, pa.float64()) for c in STATE + NU]
    return pa.schema(fields)


@dataclass(frozen=True)
class LeaderDataset:
    """Leader episodes: ``frame`` (long format), ``episodes`` (one row of drawn parameters each), ``meta``."""

    frame: pd.DataFrame
    episodes: pd.DataFrame
    meta: dict
    path: Path

    @property
    def content_hash(self) -> str:
        return content_hash(self.frame)

    def episode_ids(self, split: str | None = None) -> list[int]:
        ep = self.episodes
        if split is not None:
            ep = ep[ep["split"] == split]
        return [int(e) for e in ep["episode"]]

    @property
    def tracks(self) -> list[dict]:
        """The recorded tracks the ``replay`` episodes were cut from (path, sha256, samples, duration_s, events;
        empty for a synthetic dataset)."""
        return list(self.meta.get("tracks") or [])

    def family(self, episode: int) -> str:
        """The leader family of an episode (``paper`` for the spirals)."""
        row = self.episodes.loc[self.episodes["episode"] == episode, "family"]
        return str(row.iloc[0]) if len(row) else "paper"

    def states(self, episode: int) -> tuple[np.ndarray, np.ndarray]:
        """Time ``(T,)`` and state X = [eta; eta_dot] ``(T, 10)`` of one episode."""
        rows = self.frame[self.frame["episode"] == episode]
        return rows["t"].to_numpy(float), rows[list(STATE)].to_numpy(float)


def content_hash(frame: pd.DataFrame) -> str:
    """SHA-256 of the dataset's values (episode ids, times, states), independent of file encoding."""
    h = hashlib.sha256()
    h.update(frame["episode"].to_numpy(np.int64).tobytes())
    h.update(frame[["t", *STATE, *NU]].to_numpy(np.float64).tobytes())
    return h.hexdigest()


def _plain(v: object) -> object:
    """A JSON-exact Python scalar (floats keep every bit through ``repr``)."""
    return v.item() if isinstance(v, np.generic) else v


def write_dataset(path: str | Path, frame: pd.DataFrame, episodes: pd.DataFrame, config_yaml: str,
                  tracks: list[dict] | None = None) -> Path:
    """Write atomically with the schema and metadata of DESIGN §7 (a frame without ``family`` is all
    ``paper``). ``tracks``: the recorded tracks the ``replay`` episodes were cut from (each file's path, SHA-256,
    samples and cleaning, :meth:`uuvgrukf.config.track.Track.record`), kept under the metadata key ``"tracks"``."""
    path = Path(path)
    if "family" not in frame:
        frame = frame.assign(family="paper")
    if "family" not in episodes:
        episodes = episodes.assign(family="paper")
    table = pa.Table.from_pandas(frame[COLUMNS], schema=arrow_schema(), preserve_index=False)
    meta = encode_meta(
        {
            "schema_version": SCHEMA_VERSION,
            "kind": DATASET_KIND,
            "version": __version__,
            "units": UNITS,
            "config": config_yaml,
            "episodes": [{k: _plain(v) for k, v in row.items()} for row in episodes.to_dict(orient="records")],
            **({"tracks": tracks} if tracks else {}),
        }
    )
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), **meta})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return path


def read_dataset(path: str | Path) -> LeaderDataset:
    """Read and check a leader dataset; any problem is a :class:`UserError` naming the file."""
    path = Path(path)
    if not path.exists():
        raise UserError(f"dataset not found: {path} (run `uuvgrukf generate` first)")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise UserError(f"{path}: not a readable Parquet file (truncated or corrupt?): {exc}") from None
    meta = decode_meta(table.schema.metadata)
    if meta.get("kind") != DATASET_KIND:
        raise UserError(f"{path}: not a uuvgrukf leader dataset (no '{DATASET_KIND}' metadata)")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise UserError(
            f"{path}: dataset schema version {meta.get('schema_version')} is not supported "
            f"(expected {SCHEMA_VERSION}); regenerate it with `uuvgrukf generate`"
        )
    missing = [c for c in COLUMNS if c not in table.column_names]
    if missing:
        raise UserError(f"{path}: dataset is missing columns: {', '.join(missing)}")
    frame = table.select(COLUMNS).to_pandas()
    frame["split"] = frame["split"].astype(str)
    frame["family"] = frame["family"].astype(str)
    if not np.isfinite(frame[["t", *STATE, *NU]].to_numpy()).all():
        raise UserError(f"{path}: dataset contains non-finite values")
    episodes = pd.DataFrame(meta.get("episodes") or [])
    if "episode" not in episodes or "split" not in episodes:
        raise UserError(f"{path}: dataset has no episode table in its metadata")
    return LeaderDataset(frame=frame, episodes=episodes, meta=meta, path=path)
