"""Corpus folders (corpus.json)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rdkit_dance import Dance, load_corpus
from rdkit_dance.datasets import Clip, CorpusError, write_corpus


def _make(tmp_path, n=3):
    clips = []
    for i in range(n):
        d = Dance(np.zeros((30, 24, 3), np.float32), genre="house")
        p = d.save(tmp_path / f"d{i}.npz")
        m = tmp_path / f"m{i}.wav"
        m.write_bytes(b"RIFF")
        clips.append(Clip(f"c{i}", p, m, "house" if i else "waltz", "test" if i == 2 else "train",
                          {"tempo": 120 + i}))
    write_corpus(tmp_path, clips, made_by="test")
    return clips


def test_round_trip(tmp_path):
    _make(tmp_path)
    c = load_corpus(tmp_path)
    assert len(c) == 3 and c.genres == ["house", "waltz"]
    assert [x.name for x in c.train] == ["c0", "c1"] and [x.name for x in c.test] == ["c2"]
    assert c["c1"].extra == {"tempo": 121} and c.info == {"made_by": "test"}
    raw = json.loads((tmp_path / "corpus.json").read_text())
    assert raw["clips"][0]["dance"] == "d0.npz"  # relative paths
    d = c["c0"].load_dance()
    assert d.name == "c0" and d.genre == "house" and d.fps == 60
    # a folder moved elsewhere still works: paths are relative
    load_corpus(tmp_path / "corpus.json")


def test_errors(tmp_path):
    with pytest.raises(CorpusError, match="no corpus.json"):
        load_corpus(tmp_path)
    (tmp_path / "corpus.json").write_text("{not json")
    with pytest.raises(CorpusError, match="not valid JSON"):
        load_corpus(tmp_path)
    (tmp_path / "corpus.json").write_text(json.dumps({"clips": [{"name": "a", "dance": "x.npz"}]}))
    with pytest.raises(CorpusError, match="clip 0 lacks genre"):
        load_corpus(tmp_path)
    (tmp_path / "corpus.json").write_text(json.dumps({"clips": [{"name": "a", "dance": "x.npz", "genre": "g"}]}))
    with pytest.raises(CorpusError, match="dance file .*x.npz missing"):
        load_corpus(tmp_path)
    assert len(load_corpus(tmp_path, check_files=False)) == 1
    (tmp_path / "corpus.json").write_text(json.dumps({"clips": [
        {"name": "a", "dance": "x.npz", "genre": "g"}, {"name": "a", "dance": "y.npz", "genre": "g"}]}))
    with pytest.raises(CorpusError, match="appears twice"):
        load_corpus(tmp_path, check_files=False)
    (tmp_path / "corpus.json").write_text(json.dumps({"clips": [
        {"name": "a", "dance": "x.npz", "genre": "g", "split": "dev"}]}))
    with pytest.raises(CorpusError, match="split 'dev'"):
        load_corpus(tmp_path, check_files=False)
