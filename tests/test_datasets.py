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


BAD_CORPUS = [
    ("a JSON list", "[1, 2]", r"expected an object with a 'clips' list, got list"),
    ("clips not a list", '{"clips": {"a": 1}}',
     r"expected an object with a 'clips' list, got 'clips' of type dict"),
    ("clip not an object", '{"clips": [7]}', r"clip 0 is not an object \(got int\)"),
    ('"dance": 42', '{"clips": [{"name": "a", "dance": 42, "genre": "g"}]}',
     r"clip 'a': 'dance' must be a path string, got int"),
    ('"music": []', '{"clips": [{"name": "a", "dance": "x", "genre": "g", "music": [1]}]}',
     r"clip 'a': 'music' must be a path string, got list"),
    ('"name": list', '{"clips": [{"name": ["a"], "dance": "x", "genre": "g"}]}',
     r"clip 0: 'name' must be a string, got list"),
    ('"genre": number', '{"clips": [{"name": "a", "dance": "x", "genre": 3}]}',
     r"clip 'a': 'genre' must be a string, got int"),
    ('"split": null', '{"clips": [{"name": "a", "dance": "x", "genre": "g", "split": null}]}',
     r"clip 'a': 'split' must be a string, got NoneType"),
    ("100k-deep nesting", "[" * 100_000 + "]" * 100_000,
     r"JSON nesting 100000 deep is more than the limit of 200 \(set RDKIT_DANCE_MAX_DEPTH"),
    ("not UTF-8", b"\xff\xfe\x00{", r"not UTF-8 text"),
    ("NUL in a path", '{"clips": [{"name": "a", "dance": "x\\u0000y", "genre": "g"}]}',
     r"clip 'a': dance file .* missing"),
]


@pytest.mark.parametrize("label,text,message", BAD_CORPUS, ids=[b[0] for b in BAD_CORPUS])
def test_malformed_corpus_json(tmp_path, label, text, message):
    path = tmp_path / "corpus.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(CorpusError, match=message) as info:
        load_corpus(tmp_path)
    assert str(info.value).startswith(f"{path}: ")


def test_corpus_size_limit(tmp_path, monkeypatch):
    _make(tmp_path)
    monkeypatch.setenv("RDKIT_DANCE_MAX_JSON_BYTES", "100")
    with pytest.raises(CorpusError, match=r"corpus\.json: the file's size, [\d,]+ bytes, is "
                                          r"more than the limit of 100"):
        load_corpus(tmp_path)


def test_clip_of_17_joints_fails_at_load(tmp_path):
    from rdkit_dance import FormatError
    Dance(np.full((30, 17, 3), 0.5, np.float32)).save(tmp_path / "coco.npz")
    write_corpus(tmp_path, [Clip("k", tmp_path / "coco.npz", None, "g")])
    clip = load_corpus(tmp_path)["k"]
    with pytest.raises(FormatError, match=r"coco\.npz: expected 24 joints, got 17"):
        clip.load_dance()
    assert clip.load_dance(num_joints=None).num_joints == 17
