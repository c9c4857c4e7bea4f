"""The data card and example figure that generation writes next to a dataset (``tiny_dataset``)."""

import re
import struct
import zlib

import numpy as np
import pytest

from learn.dataset.datacard import FIGURE
from learn.io import is_temp_file

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def card(tiny_dataset):
    return (tiny_dataset.path / "datacard.md").read_text()


def table(text: str, heading: str) -> list[list[str]]:
    """Body rows of the markdown table under ``## heading``."""
    section = text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("|")]
    return [[c.strip() for c in r.strip("|").split("|")] for r in rows[2:]]


def png_chunks(data: bytes):
    """(type, body) of every chunk, checking each CRC."""
    assert data[:8] == PNG_SIGNATURE
    pos = 8
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        assert crc == zlib.crc32(kind + body), f"bad CRC in {kind!r}"
        yield kind, body
        pos += 12 + length


def test_datacard_names_dataset_and_counts_traces_and_shards(tiny_dataset, card):
    m = tiny_dataset.manifest
    assert card.splitlines()[0] == f"# Data card: {tiny_dataset.path.resolve().name}"
    assert f"- traces: {len(tiny_dataset)} in {m['n_shards']} shard(s) of up to {m['shard_size']}" in card
    assert len(tiny_dataset) == 96 and m["n_shards"] == 3
    assert f"- angles per trace: {m['n_angles']} " in card
    assert f"plan hash: `{m['plan_hash'][:16]}`" in card


def test_datacard_counts_per_wear_level_match_labels(tiny_dataset, card):
    labels = tiny_dataset.labels
    rows = table(card, "Counts per wear level")
    levels = tiny_dataset.manifest["wear_levels_mm"]
    assert [float(r[0]) for r in rows] == levels  # one row per wear level, in order
    counts = labels.groupby("wear_mm").size()
    depth = labels.groupby("wear_mm")["tread_depth_mm"].first()
    for (_, d, c), level in zip(rows, levels, strict=True):
        assert int(c) == counts[level] == tiny_dataset.manifest["counts_per_wear_level"][f"{level:g}"]
        assert float(d) == pytest.approx(depth[level], abs=5e-6 * depth[level])
    assert sum(int(r[2]) for r in rows) == len(labels)


def test_datacard_regimes_and_ranges_match_labels(tiny_dataset, card):
    labels = tiny_dataset.labels
    regimes = {r[0]: int(r[1]) for r in table(card, "Slip regimes")}
    assert regimes == {k: int(v) for k, v in labels["regime"].value_counts().items()}
    assert sum(regimes.values()) == len(labels)
    ranges = {r[0]: [float(x) for x in r[1:]] for r in table(card, "Ranges of the label columns")}
    for col in ("wear_mm", "tread_depth_mm", "load_N", "pressure_kPa", "speed_kmh", "slip_ratio"):
        v = labels[col]
        np.testing.assert_allclose(ranges[col], [v.min(), v.max(), v.mean()], rtol=1e-5, atol=1e-9, err_msg=col)
    assert not {"shard", "row", "trace_id", "wear_level"} & set(ranges)  # bookkeeping columns left out


def test_datacard_links_the_figure(tiny_dataset, card):
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", card)
    assert links == [FIGURE]
    assert (tiny_dataset.path / links[0]).is_file()


def test_figure_is_a_complete_non_blank_png(tiny_dataset):
    data = (tiny_dataset.path / FIGURE).read_bytes()
    chunks = list(png_chunks(data))
    assert chunks[0][0] == b"IHDR" and chunks[-1][0] == b"IEND"
    width, height = struct.unpack(">II", chunks[0][1][:8])
    assert width > height > 100  # two panels side by side
    import matplotlib.image

    pixels = matplotlib.image.imread(tiny_dataset.path / FIGURE)
    assert pixels.shape[:2] == (height, width)
    assert pixels[..., :3].std() > 0.01  # something was drawn
    assert len(np.unique(pixels[..., :3].reshape(-1, 3), axis=0)) > 20  # traces in several colours


def test_no_temporary_files_left(tiny_dataset):
    assert not [p for p in tiny_dataset.path.rglob("*") if is_temp_file(p)]
