"""Interpolating a whole dance: key motions on beats -> top and bottom code sequences.

* :func:`decode_spans` fills a batch of spans of one level between key codes (checked
  inputs, padded batches, the network's key/value cache);
* :func:`plan_top_keys` reconciles key motions that share a top code slot;
* :func:`interpolate_dance` is coarse to fine over a dance (paper 2.3): the top spans first,
  then every bottom span reading the top codes that cover it;
* :func:`load_interpolators` reads the two levels from a folder.

**Top spans and collisions** (see :func:`plan_top_keys`): the top sequence is one code per
16-frame slot for the whole dance, decided once. A key motion at frame f claims top slot
``f // 16``; when several consecutive key frames fall into one slot (common: 3.75 Hz is one
or two top codes per beat), the key whose frame is nearest the slot's centre keeps the slot
(ties: the earlier one) and the others' top codes are dropped (their bottom codes stay
exact). Top spans run between consecutive *distinct* key slots. Each bottom span reads the
slice of that global top sequence covering it, so two bottom spans in one top slot see the
same top code and the bottom level always has a consistent top context.

The network itself is in :mod:`.network`; forming training spans the same way is
:func:`rdkit_dance.train.interpolator.spans_from_codes`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from ..checkpoint import CheckpointError
from ..errors import InterpolatorError
from ..skeleton import BOTTOM_RATE, CODE_RATIO, TOP_RATE
from .network import PoseInterpolator

__all__ = ["decode_spans", "plan_top_keys", "interpolate_dance", "load_interpolators",
           "check_decoding", "check_generation_options", "DECODING_OPTIONS"]

#: Generation options (:data:`rdkit_dance.interpolator.GENERATION_DEFAULTS`) that are
#: decoding settings -> the argument of :func:`interpolate_dance` each one sets.
DECODING_OPTIONS = {"interp_temperature": "temperature", "interp_top_k": "top_k",
                    "interp_top_p": "top_p", "repeat_penalty": "repeat_penalty",
                    "max_hold": "max_hold"}


def check_decoding(temperature: float = 0.0, top_k: int | None = None,
                   top_p: float | None = None, repeat_penalty: float = 0.0,
                   max_hold: int | None = None, names: dict[str, str] | None = None) -> None:
    """Refuse decoding settings that mean nothing, naming the setting.

    ``temperature`` finite and >= 0 (0: greedy); ``top_k`` None or an integer >= 1;
    ``top_p`` None or in (0, 1]; ``repeat_penalty`` finite and >= 0; ``max_hold`` None or an
    integer >= 1. ``names`` maps these argument names to the names the caller knows them by
    (the generation options' ``interp_temperature``, ...), for the message.

    Raises
    ------
    InterpolatorError
        A setting out of its range, naming it and its value.
    """
    names = names or {}

    def bad(arg: str, value: Any, want: str) -> InterpolatorError:
        return InterpolatorError(f"{names.get(arg, arg)} must be {want}, got {value!r}")

    def number(x: Any) -> bool:
        return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)

    def integer(x: Any) -> bool:
        return isinstance(x, (int, np.integer)) and not isinstance(x, bool)

    if not number(temperature) or not np.isfinite(temperature) or temperature < 0:
        raise bad("temperature", temperature, "a finite number >= 0 (0: greedy)")
    if top_k is not None and (not integer(top_k) or top_k < 1):
        raise bad("top_k", top_k, "None or an integer >= 1")
    if top_p is not None and (not number(top_p) or not 0 < top_p <= 1):
        raise bad("top_p", top_p, "None or a number in (0, 1]")
    if not number(repeat_penalty) or not np.isfinite(repeat_penalty) or repeat_penalty < 0:
        raise bad("repeat_penalty", repeat_penalty, "a finite number >= 0")
    if max_hold is not None and (not integer(max_hold) or max_hold < 1):
        raise bad("max_hold", max_hold, "None or an integer >= 1")


def check_generation_options(options: dict[str, Any], where: str = "generation") -> None:
    """Refuse generation option values out of range, naming the option and where it was set.

    Decoding options (:data:`DECODING_OPTIONS`) as :func:`check_decoding`; the walk's
    ``merge_similar`` and ``neighbour_weight`` in [0, 1], ``neighbours`` an integer >= 0
    (:func:`rdkit_dance.graph.walk_graph`), ``walk_seed_from_music`` and ``root_from_feet``
    bools. Options not named here are not looked at.

    Raises
    ------
    InterpolatorError
        ``"<option> in <where> must be ..., got <value>"``.
    """
    given = {arg: options[o] for o, arg in DECODING_OPTIONS.items() if o in options}
    names = {arg: f"{o} in {where}" for o, arg in DECODING_OPTIONS.items()}
    check_decoding(**given, names=names)
    for name in ("merge_similar", "neighbour_weight"):
        v = options.get(name, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not 0.0 <= v <= 1.0:
            raise InterpolatorError(f"{name} in {where} must be a number in [0, 1], got {v!r}")
    k = options.get("neighbours", 0)
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise InterpolatorError(f"neighbours in {where} must be an integer >= 0, got {k!r}")
    for name in ("walk_seed_from_music", "root_from_feet"):
        if not isinstance(options.get(name, False), (bool, np.bool_)):
            raise InterpolatorError(f"{name} in {where} must be true or false, got "
                                    f"{options[name]!r}")


def _check_codes(name: str, codes: np.ndarray, size: int) -> np.ndarray:
    arr = np.asarray(codes)
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or not np.array_equal(arr, np.round(arr)):
            raise InterpolatorError(f"{name} must be integer codes, got dtype {arr.dtype}")
    arr = arr.astype(np.int64)
    bad = (arr < 0) | (arr >= size)
    if bad.any():
        raise InterpolatorError(f"{name}: code {int(arr[bad].flat[0])} is outside the codebook "
                                f"(valid codes are 0..{size - 1})")
    return arr


def decode_spans(model: PoseInterpolator, starts: Sequence[int], ends: Sequence[int],
                 lengths: Sequence[int], style: np.ndarray | None = None,
                 tops: Sequence[np.ndarray] | None = None, offsets: Sequence[int] | None = None,
                 batch_size: int | None = None, temperature: float = 0.0, top_k: int | None = None,
                 seed: int | None = None, repeat_penalty: float = 0.0,
                 top_p: float | None = None, max_hold: int | None = None) -> list[np.ndarray]:
    """Fill in spans between key codes, all in padded batches with a key/value cache.

    Parameters
    ----------
    model : PoseInterpolator
    starts, ends : sequence of int [length S]
        Key codes ``p_start`` and ``p_end`` of each span.
    lengths : sequence of int [length S]
        Codes per span N, both keys included (N >= 2, N <= ``max_span``).
    style : np.ndarray [shape=(style_dim,) or (S, style_dim)], optional
        Required unless the model was trained with ``use_style=False``.
    tops : sequence of np.ndarray, optional
        Bottom model: the top codes covering each span (``offset`` and N fix how many:
        ``(offset + N - 1) // 4 + 1``).
    offsets : sequence of int, optional
        Bottom model: ``start_code % 4`` of each span.
    batch_size : int, optional
        Spans per batch; ``None`` decodes all at once, 1 one at a time.
    temperature, top_k, top_p, seed
        Sampling (see :meth:`PoseInterpolator.generate`): softmax at ``temperature``, kept to
        the ``top_k`` likeliest codes and to the nucleus of probability ``top_p``;
        ``temperature=0`` is greedy (``top_k`` and ``top_p`` then change nothing).
    repeat_penalty : float
        Subtracted from the logit of the previous code before each pick (0: none).
    max_hold : int, optional
        The minimum-change rule: a code held ``max_hold`` times in a row (``p_start``
        included) is not picked again (None: none).

    Returns
    -------
    list of np.ndarray [shape=(N_i,)], int64
        ``out[i][0] == starts[i]`` and ``out[i][-1] == ends[i]``.

    Raises
    ------
    InterpolatorError
        Span shorter than 2 or longer than ``max_span``, codes outside a codebook, missing or
        wrong-sized style or top codes, decoding settings out of range (:func:`check_decoding`).
    """
    check_decoding(temperature, top_k, top_p, repeat_penalty, max_hold)
    cfg = model.config
    n_spans = len(lengths)
    if len(starts) != n_spans or len(ends) != n_spans:
        raise InterpolatorError(f"starts, ends and lengths differ in length "
                                f"({len(starts)}, {len(ends)}, {n_spans})")
    if n_spans == 0:
        return []
    lengths_a = np.asarray(lengths, dtype=np.int64)
    short = np.nonzero(lengths_a < 2)[0]
    if short.size:
        raise InterpolatorError(f"span {short[0]} has length {lengths_a[short[0]]}: a span holds "
                                "both key motions, so it needs at least 2 codes")
    long_ = np.nonzero(lengths_a > cfg.max_span)[0]
    if long_.size:
        raise InterpolatorError(f"span {long_[0]} has {lengths_a[long_[0]]} {cfg.level} codes; "
                                f"this model handles at most max_span={cfg.max_span} (add key "
                                "frames or train with a larger max_span)")
    starts_a = _check_codes("starts", starts, cfg.codebook_size)
    ends_a = _check_codes("ends", ends, cfg.codebook_size)
    style_t = None
    if cfg.use_style:
        if style is None:
            raise InterpolatorError("style is required: this interpolator was trained with a "
                                    "style vector (get one from StyleEncoder.style_for_genre)")
        st = np.asarray(style, dtype=np.float32)
        if st.ndim == 1:
            st = np.broadcast_to(st, (n_spans, st.shape[0]))
        if st.shape != (n_spans, cfg.style_dim) or not np.all(np.isfinite(st)):
            raise InterpolatorError(f"style must be finite with shape ({cfg.style_dim},) or "
                                    f"({n_spans}, {cfg.style_dim}), got {np.shape(style)}")
        style_t = torch.from_numpy(np.array(st, dtype=np.float32))
    offsets_a = np.zeros(n_spans, dtype=np.int64) if offsets is None else np.asarray(offsets, np.int64)
    if cfg.level == "bottom" and (offsets_a.shape != (n_spans,) or (offsets_a < 0).any()
                                  or (offsets_a >= CODE_RATIO).any()):
        raise InterpolatorError(f"offsets must be {n_spans} values in 0..{CODE_RATIO - 1}")
    top_list: list[np.ndarray] = []
    if cfg.level == "bottom":
        if tops is None or len(tops) != n_spans:
            raise InterpolatorError("the bottom model needs one array of top codes per span")
        for i, t in enumerate(tops):
            t = _check_codes(f"tops[{i}]", np.asarray(t).reshape(-1), cfg.top_codebook_size)
            need = (offsets_a[i] + lengths_a[i] - 1) // CODE_RATIO + 1
            if len(t) != need:
                raise InterpolatorError(f"tops[{i}] has {len(t)} top codes; a span of "
                                        f"{lengths_a[i]} bottom codes at offset {offsets_a[i]} "
                                        f"covers {need}")
            top_list.append(t)
    dtype = model.head.weight.dtype
    gen = None
    if seed is not None:
        gen = torch.Generator().manual_seed(int(seed))
    step = n_spans if batch_size is None else max(1, int(batch_size))
    out: list[np.ndarray] = []
    for a in range(0, n_spans, step):
        idx = slice(a, a + step)
        n_t = torch.from_numpy(lengths_a[idx])
        kwargs: dict[str, Any] = {}
        if style_t is not None:
            kwargs["style"] = style_t[idx].to(dtype)
        if cfg.level == "bottom":
            chunk = top_list[idx]
            width = max(len(t) for t in chunk)
            padded = np.zeros((len(chunk), width), dtype=np.int64)
            for i, t in enumerate(chunk):
                padded[i, :len(t)] = t
            kwargs.update(top=torch.from_numpy(padded),
                          top_len=torch.tensor([len(t) for t in chunk]),
                          offset=torch.from_numpy(offsets_a[idx]))
        codes = model.generate(torch.from_numpy(starts_a[idx]), torch.from_numpy(ends_a[idx]), n_t,
                               temperature=temperature, top_k=top_k, generator=gen,
                               repeat_penalty=repeat_penalty, top_p=top_p, max_hold=max_hold,
                               **kwargs)
        for row, n in zip(codes.numpy(), lengths_a[idx]):
            out.append(row[:n].copy())
    return out


# -- spans over a dance ------------------------------------------------------------------------

def _check_key_frames(key_frames: Sequence[int], n_frames: int) -> np.ndarray:
    f = np.asarray(key_frames)
    if f.ndim != 1 or len(f) < 2:
        raise InterpolatorError(f"need at least 2 key frames to interpolate between, got "
                                f"{f.size} (a clip shorter than two beats?)")
    if not np.issubdtype(f.dtype, np.integer):
        raise InterpolatorError(f"key_frames must be integer frame indices, got {f.dtype}")
    f = f.astype(np.int64)
    if (np.diff(f) <= 0).any():
        i = int(np.nonzero(np.diff(f) <= 0)[0][0])
        raise InterpolatorError(f"key_frames must increase strictly: frame {f[i + 1]} follows "
                                f"{f[i]} (at index {i + 1})")
    if f[0] < 0 or f[-1] >= n_frames:
        raise InterpolatorError(f"key_frames must lie in 0..{n_frames - 1} (n_frames={n_frames}), "
                                f"got {f[0]}..{f[-1]}")
    return f


def plan_top_keys(key_frames: Sequence[int], key_top: Sequence[int]
                  ) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """Reconcile key motions that share a top code slot (a decision the paper leaves open).

    A key frame f claims top slot ``f // 16``. Two key frames share a slot only when they are
    under 16 frames apart (above 225 BPM: very fast music, or a track beat-tracked at double
    time), but then each comes with its own top code.
    The top sequence has one code per slot for the whole dance, decided once, so only one can
    stay: the key whose frame is nearest the slot's centre (frame ``16 s + 7.5``, the key that
    best represents the slot; ties go to the earlier key). The other keys keep their bottom
    codes (the bottom level resolves them, reading the shared top code as context).

    Parameters
    ----------
    key_frames : sequence of int [shape=(K,)]
        Strictly increasing motion frames (60 fps).
    key_top : sequence of int [shape=(K,)]
        Top code of each key motion.

    Returns
    -------
    slots : np.ndarray [shape=(K',)], int64
        Distinct key slots, increasing (K' <= K).
    codes : np.ndarray [shape=(K',)], int64
        The top code kept in each slot.
    conflicts : list of dict
        One per dropped key: ``{"slot", "kept_frame", "dropped_frame", "kept_code",
        "dropped_code"}`` (for diagnostics; an empty list when no two keys share a slot).
    """
    frames = np.asarray(key_frames, dtype=np.int64)
    tops = np.asarray(key_top, dtype=np.int64)
    slots_all = frames // TOP_RATE
    slots, codes, conflicts = [], [], []
    i = 0
    while i < len(frames):
        j = i
        while j + 1 < len(frames) and slots_all[j + 1] == slots_all[i]:
            j += 1
        s = int(slots_all[i])
        centre = TOP_RATE * s + (TOP_RATE - 1) / 2
        group = range(i, j + 1)
        keep = min(group, key=lambda g: (abs(frames[g] - centre), g))
        slots.append(s)
        codes.append(int(tops[keep]))
        for g in group:
            if g != keep:
                conflicts.append({"slot": s, "kept_frame": int(frames[keep]),
                                  "dropped_frame": int(frames[g]), "kept_code": int(tops[keep]),
                                  "dropped_code": int(tops[g])})
        i = j + 1
    return np.asarray(slots, np.int64), np.asarray(codes, np.int64), conflicts


def _bottom_span_geometry(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end bottom-code index of each span between consecutive key frames."""
    idx = frames // BOTTOM_RATE
    same = np.nonzero(np.diff(idx) == 0)[0]
    if same.size:
        i = int(same[0])
        raise InterpolatorError(f"key frames {frames[i]} and {frames[i + 1]} fall into the same "
                                f"bottom code (one per {BOTTOM_RATE} frames); key frames must be "
                                f"in different {BOTTOM_RATE}-frame slots")
    return idx[:-1], idx[1:]


def interpolate_dance(top_model: PoseInterpolator, bottom_model: PoseInterpolator,
                      key_frames: Sequence[int], key_motions: Sequence[tuple[int, int]],
                      n_frames: int, style: np.ndarray | None = None, temperature: float = 0.0,
                      top_k: int | None = None, seed: int | None = None,
                      batch_size: int | None = None, return_info: bool = False,
                      reuse: tuple[np.ndarray, np.ndarray, dict] | None = None,
                      repeat_penalty: float = 0.0, top_p: float | None = None,
                      max_hold: int | None = None) -> Any:
    """Full top and bottom code sequences for a dance with key motions on given frames.

    Coarse to fine (paper 2.3): the top model fills every top span, then the bottom model fills
    every bottom span reading the top codes that cover it; within a level all spans decode as
    one padded batch.

    * Top: the key motions' top codes go in slots ``f // 16``, collisions reconciled by
      :func:`plan_top_keys`; spans between consecutive distinct key slots are generated.
    * Bottom: the key motions' bottom codes go in slots ``f // 4``; each span between two
      consecutive key frames is generated with T = the global top codes of slots
      ``start // 4 .. end // 4`` (so spans inside one top slot share that top code).
    * Before the first and after the last key frame there is nothing to interpolate towards:
      those codes hold the first / last key code. Put key frames at 0 and ``n_frames - 1`` to
      have the whole dance generated.

    Parameters
    ----------
    top_model, bottom_model : PoseInterpolator
        Levels ``'top'`` and ``'bottom'`` (:func:`load_interpolators`).
    key_frames : sequence of int [shape=(K,)]
        Strictly increasing motion frames (60 fps), K >= 2, in ``0 .. n_frames - 1``.
    key_motions : sequence of (int, int) [length K]
        ``(top_code, bottom_code)`` of each key motion (``top[f // 16], bottom[f // 4]`` of its clip).
    n_frames : int
        Length of the dance, frames.
    style : np.ndarray [shape=(style_dim,)], optional
        S from :meth:`StyleEncoder.style_for_genre` or ``style_from_clip``; required unless the
        models were trained with ``use_style=False``.
    temperature, top_k, top_p, seed
        Sampling; the default ``temperature=0`` is greedy argmax (eq. 4), deterministic.
    repeat_penalty : float
        Logit penalty on holding the previous code, both levels (:func:`decode_spans`; 0:
        none, the paper's decoding).
    max_hold : int, optional
        The minimum-change rule of :func:`decode_spans`, both levels (None: none).
    batch_size : int, optional
        Spans per decoding batch (``None``: all at once; 1: one at a time).
    return_info : bool
        Also return a dict with the spans, the top-slot conflicts and which spans were decoded
        (``"decoded": {"top": [span indices], "bottom": [...]}``).
    reuse : (top_codes, bottom_codes, info), optional
        An earlier result of this function (``return_info=True``) for the same ``n_frames``,
        models and style, decoded greedily. Every span whose key codes, slots and (bottom
        level) covering top codes are unchanged is copied from it bitwise; only the others
        are decoded. This is partial regeneration after an edit of a few key motions (the
        studio, docs/studio.md): a greedy span depends on nothing else.

    Returns
    -------
    top_codes : np.ndarray [shape=(ceil(n_frames / 16),)], int64
    bottom_codes : np.ndarray [shape=(ceil(n_frames / 4),)], int64
    info : dict, only with ``return_info``

    Raises
    ------
    InterpolatorError
        Fewer than 2 key frames, frames out of order or range, two key frames in one bottom
        code, codes outside a codebook, a span longer than a model's ``max_span``, wrong style,
        ``reuse`` of another length or with ``temperature > 0`` (a sampled span depends on
        the batch it was drawn in).
    """
    if top_model.config.level != "top" or bottom_model.config.level != "bottom":
        raise InterpolatorError("pass (top_model, bottom_model) in that order: got levels "
                                f"{top_model.config.level!r}, {bottom_model.config.level!r}")
    if bottom_model.config.top_codebook_size != top_model.config.codebook_size:
        raise InterpolatorError(f"the bottom model reads {bottom_model.config.top_codebook_size} "
                                f"top codes but the top model makes {top_model.config.codebook_size}")
    n_frames = int(n_frames)
    frames = _check_key_frames(key_frames, n_frames)
    km = np.asarray(key_motions)
    if km.shape != (len(frames), 2):
        raise InterpolatorError(f"key_motions must be {len(frames)} (top, bottom) pairs, one per "
                                f"key frame; got shape {km.shape}")
    key_top = _check_codes("key_motions top codes", km[:, 0], top_model.config.codebook_size)
    key_bot = _check_codes("key_motions bottom codes", km[:, 1], bottom_model.config.codebook_size)
    n_top = -(-n_frames // TOP_RATE)
    n_bot = -(-n_frames // BOTTOM_RATE)
    b_start, b_end = _bottom_span_geometry(frames)     # checked before any decoding work
    old_top = old_bot = None
    old_top_spans: set = set()
    old_bot_spans: set = set()
    if reuse is not None:
        old_top, old_bot, old_info = reuse
        old_top, old_bot = np.asarray(old_top), np.asarray(old_bot)
        if old_top.shape != (n_top,) or old_bot.shape != (n_bot,):
            raise InterpolatorError(f"reuse: codes of shapes {old_top.shape}, {old_bot.shape} "
                                    f"do not fit a dance of {n_frames} frames "
                                    f"(({n_top},), ({n_bot},))")
        if temperature > 0:
            raise InterpolatorError("reuse needs greedy decoding (temperature=0): a sampled "
                                    "span depends on the batch it was drawn in")
        old_top_spans = {tuple(x) for x in old_info["top_spans"]}
        old_bot_spans = {tuple(x) for x in old_info["bottom_spans"]}

    # Top level: one code per slot for the whole dance, decided once.
    slots, slot_codes, conflicts = plan_top_keys(frames, key_top)
    top = np.full(n_top, -1, dtype=np.int64)
    top[slots] = slot_codes
    top_spans = list(zip(slots[:-1], slots[1:]))
    # A top span is kept when the same two key slots held the same two codes before.
    todo_top = [k for k, (a, b) in enumerate(top_spans)
                if old_top is None or (int(a), int(b)) not in old_top_spans
                or old_top[a] != top[a] or old_top[b] != top[b]]
    for k, (a, b) in enumerate(top_spans):
        if old_top is not None and k not in todo_top:
            top[a:b + 1] = old_top[a:b + 1]
    if todo_top:
        nxt = [k + 1 for k in todo_top]
        filled = decode_spans(top_model, slot_codes[todo_top], slot_codes[nxt],
                              [top_spans[k][1] - top_spans[k][0] + 1 for k in todo_top],
                              style=style, batch_size=batch_size, temperature=temperature,
                              top_k=top_k, seed=seed, repeat_penalty=repeat_penalty,
                              top_p=top_p, max_hold=max_hold)
        for k, codes in zip(todo_top, filled):
            a, b = top_spans[k]
            top[a:b + 1] = codes
    top[:slots[0]] = slot_codes[0]
    top[slots[-1] + 1:] = slot_codes[-1]

    # Bottom level: spans between consecutive key frames, top context = the covering slice.
    bottom = np.full(n_bot, -1, dtype=np.int64)
    bottom[frames // BOTTOM_RATE] = key_bot
    tops = [top[a // CODE_RATIO:b // CODE_RATIO + 1] for a, b in zip(b_start, b_end)]
    # A bottom span is kept when its key codes and the top codes it reads are unchanged.
    todo_bot = [k for k, (a, b) in enumerate(zip(b_start, b_end))
                if old_bot is None or (int(a), int(b)) not in old_bot_spans
                or old_bot[a] != key_bot[k] or old_bot[b] != key_bot[k + 1]
                or not np.array_equal(old_top[a // CODE_RATIO:b // CODE_RATIO + 1], tops[k])]
    for k, (a, b) in enumerate(zip(b_start, b_end)):
        if old_bot is not None and k not in todo_bot:
            bottom[a:b + 1] = old_bot[a:b + 1]
    if todo_bot:
        filled = decode_spans(bottom_model, key_bot[todo_bot], key_bot[[k + 1 for k in todo_bot]],
                              (b_end - b_start + 1)[todo_bot], style=style,
                              tops=[tops[k] for k in todo_bot],
                              offsets=b_start[todo_bot] % CODE_RATIO, batch_size=batch_size,
                              temperature=temperature, top_k=top_k,
                              seed=None if seed is None else seed + 1,
                              repeat_penalty=repeat_penalty, top_p=top_p, max_hold=max_hold)
        for k, codes in zip(todo_bot, filled):
            bottom[b_start[k]:b_end[k] + 1] = codes
    bottom[:b_start[0]] = key_bot[0]
    bottom[b_end[-1] + 1:] = key_bot[-1]
    if return_info:
        info = {"top_spans": [(int(a), int(b)) for a, b in top_spans],
                "bottom_spans": [(int(a), int(b)) for a, b in zip(b_start, b_end)],
                "conflicts": conflicts, "decoded": {"top": todo_top, "bottom": todo_bot}}
        return top, bottom, info
    return top, bottom


def load_interpolators(folder: str | Path) -> tuple[PoseInterpolator, PoseInterpolator]:
    """``(top_model, bottom_model)`` from a folder written by
    :func:`rdkit_dance.train.interpolator.train_interpolator` (``top.pt``, ``bottom.pt``).

    Raises
    ------
    CheckpointError
        A file is missing or corrupt, or the two files hold the wrong levels.
    """
    folder = Path(folder)
    top, bottom = PoseInterpolator.load(folder / "top.pt"), PoseInterpolator.load(folder / "bottom.pt")
    if top.config.level != "top" or bottom.config.level != "bottom":
        raise CheckpointError(f"{folder}: top.pt/bottom.pt hold levels {top.config.level!r}/"
                              f"{bottom.config.level!r}")
    return top, bottom
