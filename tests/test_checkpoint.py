"""Shared checkpoint helpers: atomic writes, weights_only loads, clear errors."""
from __future__ import annotations

from dataclasses import dataclass

import pytest

torch = pytest.importorskip("torch")

from rdkit_dance.checkpoint import (CheckpointError, config_from_dict, load_checkpoint,  # noqa: E402
                                    save_checkpoint)


@dataclass(frozen=True)
class Cfg:
    width: int = 8
    sizes: tuple = (1, 2)


def test_round_trip(tmp_path):
    m = torch.nn.Linear(3, 2)
    p = save_checkpoint(tmp_path / "m.pt", "toy", Cfg(width=4), {"model": m.state_dict()},
                        {"step": 7})
    cfg, state, extra = load_checkpoint(p, "toy", Cfg)
    assert cfg == Cfg(width=4, sizes=(1, 2)) and extra == {"step": 7}
    assert torch.equal(state["model"]["weight"], m.weight.detach())
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*tmp"))


def test_errors(tmp_path):
    with pytest.raises(CheckpointError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "none.pt", "toy")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage" * 10)
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(bad, "toy")
    torch.save({"hello": 1}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not an rdkit_dance checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt", "toy")
    p = save_checkpoint(tmp_path / "m.pt", "toy", Cfg(), {})
    with pytest.raises(CheckpointError, match="a 'toy' checkpoint, expected 'tokenizer'"):
        load_checkpoint(p, "tokenizer")
    with pytest.raises(CheckpointError, match="fields this version of Cfg does not know: depth"):
        config_from_dict(Cfg, {"width": 1, "depth": 3})


def test_hostile_pickle_refused(tmp_path):
    class Evil:
        def __reduce__(self):
            import os
            return (os.system, (f"touch {tmp_path}/pwned",))
    torch.save({"format": "rdkit_dance", "x": Evil()}, tmp_path / "evil.pt")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "evil.pt", "toy")
    assert not (tmp_path / "pwned").exists()


def test_version_mismatch(tmp_path):
    torch.save({"format": "rdkit_dance", "version": 999, "kind": "toy", "config": {}, "state": {}},
               tmp_path / "new.pt")
    with pytest.raises(CheckpointError, match="checkpoint version 999"):
        load_checkpoint(tmp_path / "new.pt", "toy")
