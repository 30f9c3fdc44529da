"""Detail codes for a code sequence that has none, looked up in the training clips' own.

A tokenizer with detail codes (``TokenizerConfig.detail_layers``) can keep a table of the
training clips' bottom ids and details (:meth:`~rdkit_dance.vqvae.Tokenizer.set_detail_table`);
a generated sequence, which has ids only, then takes for slot i the details of a training
slot whose ids around it are the same: i-2..i+2, else i-1..i+1, else i alone (the middle
one of the training slots that match: one fixed choice), and -1 (no detail) for an id the
table never saw. Measured in docs/tokenizer.md ("Details for generated codes"): on in the
``mocap`` preset (``detail_lookup``), off in the others.

Also what a :class:`~rdkit_dance.vqvae.Tokenizer` decode does with details: the check of
given ones (:func:`check_codes`) and filling in missing ones (:func:`fill`: the table, else
the detail predictor, else none). Not here: the codes themselves
(:mod:`rdkit_dance.vqvae.network`).
"""
from __future__ import annotations

from typing import Any, Iterable, Sequence

import numpy as np
import torch

__all__ = ["LOOKUP_CONTEXTS", "check_codes", "detail_table", "context_index", "lookup",
           "source", "set_table", "lookup_for", "fill"]

#: Context half-widths tried, widest first: 5, 3, then 1 slot.
LOOKUP_CONTEXTS = (2, 1, 0)


def check_codes(detail, n_bottom: int, layers: int, num_codes: int) -> np.ndarray:
    """Detail codes as (n_bottom, L' <= layers) int64 in -1..num_codes-1 (-1: none).

    Raises
    ------
    ValueError
        Another shape or a code out of range (what decode says).
    """
    detail = np.asarray(detail).astype(np.int64, casting="unsafe")
    if detail.ndim != 2 or len(detail) != n_bottom or detail.shape[1] > layers:
        raise ValueError(f"decode: detail codes must be (bottom codes, L <= {layers}) = "
                         f"({n_bottom}, ...), got shape {detail.shape}")
    if detail.size and (detail.min() < -1 or detail.max() >= num_codes):
        raise ValueError(f"decode: detail codes must be in 0..{num_codes - 1} (or -1: none), "
                         f"got {detail.min()}..{detail.max()}")
    return detail


def detail_table(codes: Iterable[tuple[np.ndarray, np.ndarray]], layers: int
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The clips' ``(bottom (m,), detail (m, L))`` codes as one table: ids (N,) and details
    (N, L), the clips separated by a row of -1."""
    ids, details = [], []
    for b, d in codes:
        ids += [np.asarray(b, np.int64), np.array([-1])]
        details += [np.asarray(d, np.int64), np.full((1, layers), -1)]
    if not ids:
        return np.zeros(0, np.int64), np.zeros((0, layers), np.int64)
    return np.concatenate(ids), np.concatenate(details)


def context_index(ids: np.ndarray) -> dict:
    """``{(half_width, window bytes): row}`` for every context of :data:`LOOKUP_CONTEXTS`
    inside one clip of the table (int32 windows), the middle row of those that match."""
    ids = np.asarray(ids, np.int32)
    found: dict = {}
    for n in LOOKUP_CONTEXTS:
        for i in range(n, len(ids) - n):
            win = ids[i - n:i + n + 1]
            if not (win < 0).any():
                found.setdefault((n, win.tobytes()), []).append(i)
    return {k: v[len(v) // 2] for k, v in found.items()}


def lookup(index: dict, details: np.ndarray, bottom: np.ndarray) -> np.ndarray:
    """Details (m, L) int64 for bottom ids (m,) from a table's :func:`context_index` and its
    details (N, L); -1 where no context matched."""
    b = np.asarray(bottom).astype(np.int32, casting="unsafe").ravel()
    out = np.full((len(b), details.shape[1]), -1, np.int64)
    for i in range(len(b)):
        for n in LOOKUP_CONTEXTS:
            if i - n < 0 or i + n >= len(b):
                continue
            row = index.get((n, b[i - n:i + n + 1].tobytes()))
            if row is not None:
                out[i] = details[row]
                break
    return out


def source(tok: Any) -> str | None:
    """``'lookup'`` (a table), ``'predictor'`` (a trained detail predictor) or None."""
    if tok.detail_layers and len(tok.model.detail_table_ids):
        return "lookup"
    return "predictor" if tok.predicts_details else None


@torch.no_grad()
def set_table(tok: Any, clips: Sequence[Any]) -> None:
    """Store the ids and details of ``clips`` in ``tok``'s model (its checkpoint);
    ``train_tokenizer`` calls it with the training clips when ``config.detail_lookup``. An
    empty list removes the table.

    Raises
    ------
    ValueError
        The tokenizer has no detail codes.
    """
    if not tok.detail_layers:
        raise ValueError("this tokenizer has no detail codes to keep")
    ids, table = detail_table([(b, d) for _, b, d in tok.encode_many(clips, details=True)],
                              tok.detail_layers)
    dev = tok.model.mean.device
    tok.model.detail_table_ids = torch.as_tensor(ids, dtype=torch.int32, device=dev)
    tok.model.detail_table_codes = torch.as_tensor(table, dtype=torch.int32, device=dev)
    tok._lookup_index = None


def lookup_for(tok: Any, bottom: Any) -> np.ndarray:
    """:func:`lookup` in ``tok``'s table (its index built once and kept).

    Raises
    ------
    ValueError
        The tokenizer has no table (:func:`set_table`).
    """
    if source(tok) != "lookup":
        raise ValueError("this tokenizer has no detail table (set_detail_table)")
    if getattr(tok, "_lookup_index", None) is None:
        tok._lookup_index = context_index(tok.model.detail_table_ids.cpu().numpy())
    return lookup(tok._lookup_index, tok.model.detail_table_codes.cpu().numpy(), bottom)


def fill(tok: Any, top: np.ndarray, bottom: np.ndarray) -> np.ndarray | None:
    """Details for ids that come without (top (n,), bottom (4n,)): looked up, predicted
    (:meth:`~rdkit_dance.vqvae.MotionVQVAE.predict_details`) or None (the ids alone)."""
    how = source(tok)
    if how == "lookup":
        return lookup_for(tok, bottom)
    if how is None:
        return None
    dev = tok.model.mean.device
    pred = tok.model.predict_details(torch.as_tensor(top[None], device=dev),
                                     torch.as_tensor(bottom[None], device=dev))
    return pred[0].cpu().numpy()
