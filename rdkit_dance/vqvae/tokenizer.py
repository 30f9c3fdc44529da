"""The tokenizer every later stage speaks through: motion <-> codes (paper section 2.1).

:class:`Tokenizer` wraps a trained :class:`~rdkit_dance.vqvae.network.MotionVQVAE` behind a
numpy contract, with the code checks in one place::

    encode(joints (T, 24, 3))        -> top (ceil(T/16),), bottom (ceil(T/4),) int64 codes
    features(joints)                 -> the vectors those codes quantise (eq. 1's e)
    decode(top, bottom)              -> joints (4 m, 24, 3), one piece (clips, training)
    decode_chunked(top, bottom)      -> the same for any length with bounded memory (dances)
    decode_top / decode_code         -> what the top codes, or one code, stand for
    save(folder) / Tokenizer.load(p) -> tokenizer.pt (config, statistics, weights)

16 is ``TOP_RATE`` and 4 ``BOTTOM_RATE`` (frames per code at 60 fps, from
:mod:`rdkit_dance.skeleton`). Not here: the network (:mod:`rdkit_dance.vqvae.network`) or
its training (:mod:`rdkit_dance.train.tokenizer`).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

from ..checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from ..motion import Dance, MotionError, from_root_relative, validate_joints
from ..skeleton import BOTTOM_RATE, CODE_RATIO, TOP_RATE
from .config import TokenizerConfig
from . import details as detail_lib
from .network import MotionVQVAE
from .quantize import code_usage

__all__ = ["Tokenizer", "CHECKPOINT_KIND", "CHECKPOINT_FILE"]

#: What :meth:`Tokenizer.save` writes: the checkpoint kind and the file name in its folder.
CHECKPOINT_KIND = "tokenizer"
CHECKPOINT_FILE = "tokenizer.pt"
#: State-dict keys of the quantisers that only training reads
#: (:meth:`Tokenizer.save` with ``ema_state=False`` leaves them out).
_EMA_KEYS = (".ema_sum", ".ema_count")


def _pad_to(x: np.ndarray, n: int) -> np.ndarray:
    """Edge-repeat the last frame of (T, ...) up to n frames."""
    if len(x) >= n:
        return x
    return np.concatenate([x, np.repeat(x[-1:], n - len(x), axis=0)])


class Tokenizer:
    """Motion <-> codes, the interface every later stage speaks through.

    Any clip length T >= 16 frames works: the clip is padded to a multiple of 16 by repeating
    its last frame, encoded, and the codes of the padding are dropped, so a clip gets
    ``ceil(T / 16)`` top codes and ``ceil(T / 4)`` bottom codes. :meth:`decode` gives
    ``4 * len(bottom_codes)`` frames unless told ``n_frames``. Motion is 60 fps; a
    :class:`~rdkit_dance.motion.Dance` at another rate is resampled first.

    Examples
    --------
    >>> tok = Tokenizer.load("data/samples/bundle/tokenizer")     # doctest: +SKIP
    >>> top, bottom = tok.encode(dance.joints)                     # doctest: +SKIP
    >>> joints = tok.decode(top, bottom, start=dance.joints[0, 0])  # doctest: +SKIP
    """

    def __init__(self, model: MotionVQVAE) -> None:
        self.model = model.eval()
        self.config: TokenizerConfig = model.config

    @classmethod
    def create(cls, config: TokenizerConfig | str = "tiny", seed: int = 0) -> "Tokenizer":
        """An untrained tokenizer (weights drawn with ``seed``)."""
        if isinstance(config, str):
            config = TokenizerConfig.preset(config)
        torch.manual_seed(seed)
        return cls(MotionVQVAE(config))

    # -- facts -------------------------------------------------------------------------------
    @property
    def levels(self) -> int:
        return self.config.levels

    @property
    def k_top(self) -> int:
        """Number of distinct top codes (1 for a single-level tokenizer)."""
        return self.config.k_top if self.levels == 2 else 1

    @property
    def k_bottom(self) -> int:
        return self.config.k_bottom

    @property
    def fps(self) -> int:
        return self.config.fps

    @property
    def detail_layers(self) -> int:
        """L, the detail codes every bottom code carries (0: none; docs/tokenizer.md)."""
        return self.config.detail_layers

    @property
    def k_detail(self) -> int:
        """Codes per detail codebook (0 without details)."""
        return (self.config.k_detail or self.config.k_bottom) if self.detail_layers else 0

    @property
    def predicts_details(self) -> bool:
        """True when the tokenizer has a trained detail predictor."""
        return self.model.has_detail_predictor

    @property
    def detail_source(self) -> str | None:
        """Where a code sequence without details (a generated one) gets them when decoded:
        ``'lookup'`` (:meth:`set_detail_table`), ``'predictor'`` or None (the ids alone)."""
        return detail_lib.source(self)

    def set_detail_table(self, clips: Sequence[Any]) -> None:
        """Keep the ids and details of ``clips`` (the training clips) in the checkpoint for
        :meth:`lookup_details` (:func:`rdkit_dance.vqvae.details.set_table`)."""
        detail_lib.set_table(self, clips)

    def lookup_details(self, bottom_codes: Any) -> np.ndarray:
        """Details (m, L) for bottom ids (m,) from the training clips' table, by the ids
        around each slot; -1: none (:func:`rdkit_dance.vqvae.details.lookup_for`)."""
        return detail_lib.lookup_for(self, bottom_codes)

    def __repr__(self) -> str:
        c = self.config

        def k(level: str, n: int) -> str:  # a grouped level: its ids and how they are made
            g = getattr(c, f"{level}_groups", 1)
            if g == 1 or n == 1:
                return str(n)
            return f"{n} ({g} x {round(n ** (1 / g))} {c.group_mode})"
        details = f", details={c.detail_layers} x {self.k_detail}" if c.detail_layers else ""
        return (f"Tokenizer({c.name!r}, levels={c.levels}, C={c.channels}, "
                f"K_top={k('top', self.k_top)}, K_bottom={k('bottom', c.k_bottom)}{details})")

    def _device(self) -> torch.device:
        return self.model.mean.device

    # -- encode ------------------------------------------------------------------------------
    def _prepare(self, joints: Any, name: str) -> np.ndarray:
        if isinstance(joints, Dance):
            name = joints.name or name
            joints = joints.resample(self.fps).joints if joints.fps != self.fps else joints.joints
        arr = validate_joints(joints, self.config.num_joints, name=name)
        if len(arr) < TOP_RATE:
            raise MotionError(f"{name}: {len(arr)} frames is shorter than one top code "
                              f"({TOP_RATE} frames at {self.fps} fps); the tokenizer needs at "
                              f"least {TOP_RATE}")
        return arr

    def encode(self, joints: Any, name: str = "joints", details: bool = False) -> tuple:
        """Codes of one clip.

        Parameters
        ----------
        joints : np.ndarray [shape=(T, 24, 3)] or Dance
            Joint positions, metres, 60 fps, T >= 16.
        details : bool
            Also return the detail codes (``config.detail_layers``; (m, 0) without details).

        Returns
        -------
        top_codes : np.ndarray [shape=(ceil(T/16),)], int64
        bottom_codes : np.ndarray [shape=(ceil(T/4),)], int64
        detail_codes : np.ndarray [shape=(ceil(T/4), L)], int64
            Only with ``details``: for :meth:`decode`, the whole reconstruction.

        Raises
        ------
        MotionError
            Wrong joint count, NaN/inf, or fewer than 16 frames.
        """
        return self.encode_many([joints], names=[name], details=details)[0]

    def encode_many(self, clips: Sequence[Any], names: Sequence[str] | None = None,
                    batch_size: int = 64, details: bool = False) -> list[tuple]:
        """:meth:`encode` for many clips, batched; clips of equal padded length share a batch,
        so every clip gets exactly the codes :meth:`encode` gives it alone."""
        names = list(names) if names is not None else [f"clip {i}" for i in range(len(clips))]
        rels = []
        for j, n in zip(clips, names):
            arr = self._prepare(j, n)
            rels.append((arr - arr[:, :1]).reshape(len(arr), -1))
        out: list[Any] = [None] * len(rels)
        groups: dict[int, list[int]] = {}
        for i, r in enumerate(rels):
            groups.setdefault(-(-len(r) // TOP_RATE) * TOP_RATE, []).append(i)
        for t_pad, members in groups.items():
            for s in range(0, len(members), batch_size):
                chunk = members[s:s + batch_size]
                x = torch.as_tensor(np.stack([_pad_to(rels[i], t_pad) for i in chunk]),
                                    device=self._device())
                codes = [c.cpu().numpy() for c in self.model.encode(x, details=details)]
                for j, i in enumerate(chunk):   # the details only when asked for
                    T = len(rels[i])
                    n = (-(-T // TOP_RATE), -(-T // BOTTOM_RATE), -(-T // BOTTOM_RATE))
                    out[i] = tuple(c[j][:k].astype(np.int64) for c, k in zip(codes, n))
        return out

    def features(self, joints: Any, name: str = "joints") -> tuple[np.ndarray, np.ndarray]:
        """The encoder's outputs before quantisation: the vectors e that eq. 1 quantises.

        The nearest code vector of each (squared Euclidean distance to :meth:`codebook`) is
        the code :meth:`encode` gives::

            top_z, bottom_z = tok.features(joints)
            cb = tok.codebook("bottom")
            np.argmin(((bottom_z[:, None] - cb[None]) ** 2).sum(-1), axis=1)  # == bottom codes

        Parameters
        ----------
        joints : np.ndarray [shape=(T, 24, 3)] or Dance
            Joint positions, metres, 60 fps, T >= 16 (padded as in :meth:`encode`).
        name : str
            Named in error messages.

        Returns
        -------
        top_features : np.ndarray [shape=(ceil(T/16), D)], float32
            One vector per top code; all zero for a single-level tokenizer (whose top
            "codebook" is one zero vector).
        bottom_features : np.ndarray [shape=(ceil(T/4), D)], float32
            One vector per bottom code. D is the code width (``config.code_dim`` or C).

        Raises
        ------
        MotionError
            As :meth:`encode`.
        """
        arr = self._prepare(joints, name)
        rel = (arr - arr[:, :1]).reshape(len(arr), -1)
        n_top, n_bottom = -(-len(rel) // TOP_RATE), -(-len(rel) // BOTTOM_RATE)
        x = torch.as_tensor(_pad_to(rel, TOP_RATE * n_top)[None], device=self._device())
        z_top, z_bottom = self.model.features(x)
        bottom = z_bottom[0, :n_bottom].cpu().numpy()
        if z_top is None:
            return np.zeros((n_top, bottom.shape[1]), dtype=np.float32), bottom
        return z_top[0, :n_top].cpu().numpy(), bottom

    # -- decode ------------------------------------------------------------------------------
    def _check_codes(self, top: Any, bottom: Any, detail: Any = None
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        top = np.asarray(top).astype(np.int64, casting="unsafe").ravel()
        bottom = np.asarray(bottom).astype(np.int64, casting="unsafe").ravel()
        if len(bottom) == 0:
            raise ValueError("decode: no bottom codes")
        if len(top) != -(-len(bottom) // CODE_RATIO):
            raise ValueError(f"decode: {len(top)} top codes do not fit {len(bottom)} bottom "
                             f"codes (one top code per {CODE_RATIO} bottom codes: expected "
                             f"{-(-len(bottom) // CODE_RATIO)})")
        for name, c, k in (("top", top, self.k_top), ("bottom", bottom, self.k_bottom)):
            if c.min() < 0 or c.max() >= k:
                raise ValueError(f"decode: {name} codes must be in 0..{k - 1}, got "
                                 f"{c.min()}..{c.max()}")
        if detail is not None:
            detail = detail_lib.check_codes(detail, len(bottom), self.detail_layers, self.k_detail)
        return top, bottom, detail

    def _details_for(self, top: np.ndarray, bottom: np.ndarray,
                     detail: np.ndarray | None) -> np.ndarray | None:
        if detail is not None:   # given (bottom is padded to 4 x len(top))
            return _pad_to(detail, len(bottom)) if len(detail) else None
        return detail_lib.fill(self, top, bottom)

    def decode(self, top_codes: Any, bottom_codes: Any, start: np.ndarray | None = None,
               n_frames: int | None = None, detail_codes: Any = None) -> np.ndarray:
        """Joints of one code sequence.

        Parameters
        ----------
        top_codes : array-like [shape=(n,)], int
        bottom_codes : array-like [shape=(m,)], int, with ``n == ceil(m / 4)`` (CODE_RATIO)
        start : np.ndarray [shape=(3,)], optional
            Root position of the first frame, metres. If omitted the root starts at x = z = 0
            and the dance is lifted so its lowest joint touches the floor (y = 0).
        n_frames : int, optional
            Frames to return (at most 16n); default 4m.
        detail_codes : array-like [shape=(m, L')], int, optional
            From :meth:`encode` with ``details=True`` (the first L' <= L; (m, 0) or -1: none).
            Omitted: those :attr:`detail_source` fills in, else the ids alone.

        Returns
        -------
        np.ndarray [shape=(T, 24, 3)], float32
            Joints, metres; the root path is integrated from the velocity decoder.
        """
        codes = (top_codes, bottom_codes) if detail_codes is None else \
            (top_codes, bottom_codes, detail_codes)
        return self.decode_many([codes], starts=[start], n_frames=[n_frames])[0]

    def decode_many(self, codes: Sequence[tuple[Any, Any]], starts: Sequence[Any] | None = None,
                    n_frames: Sequence[int | None] | None = None,
                    batch_size: int = 64) -> list[np.ndarray]:
        """:meth:`decode` for many code sequences, batched by length; each is
        ``(top, bottom)`` or ``(top, bottom, detail)`` (as :meth:`encode_many` gives them)."""
        codes = [self._check_codes(*c) for c in codes]
        starts = list(starts) if starts is not None else [None] * len(codes)
        n_frames = list(n_frames) if n_frames is not None else [None] * len(codes)
        out: list[Any] = [None] * len(codes)
        groups: dict[int, list[int]] = {}
        for i, c in enumerate(codes):   # one batch: one length, and details given or not
            groups.setdefault((len(c[0]), None if c[2] is None else c[2].shape[1]), []).append(i)
        for (n_top, _), members in groups.items():
            for s in range(0, len(members), batch_size):
                chunk = members[s:s + batch_size]
                dev = self._device()
                top = torch.as_tensor(np.stack([codes[i][0] for i in chunk]), device=dev)
                padded = [_pad_to(codes[i][1], CODE_RATIO * n_top) for i in chunk]
                bottom = torch.as_tensor(np.stack(padded), device=dev)
                dets = [self._details_for(codes[i][0], b, codes[i][2])
                        for i, b in zip(chunk, padded)]
                detail = None if dets[0] is None else torch.as_tensor(np.stack(dets), device=dev)
                rel, vel = self.model.decode(top, bottom, detail)
                for i, r, v in zip(chunk, rel.cpu().numpy(), vel.cpu().numpy()):
                    T = n_frames[i] or BOTTOM_RATE * len(codes[i][1])
                    if not 1 <= T <= len(r):
                        raise ValueError(f"decode: n_frames must be in 1..{len(r)}, got {T}")
                    out[i] = self._integrate(r[:T], v[:T], starts[i])
        return out

    @torch.no_grad()
    def decode_chunked(self, top_codes: Any, bottom_codes: Any, start: np.ndarray | None = None,
                       n_frames: int | None = None, chunk_top: int = 256,
                       margin_top: int = 8, detail_codes: Any = None) -> np.ndarray:
        """:meth:`decode` for a code sequence of any length, with bounded memory.

        The decoders are convolutional, so the sequence is decoded in chunks of ``chunk_top``
        top codes with ``margin_top`` top codes of context on each side, and only each
        chunk's middle is kept; the root velocities are then integrated once over the whole
        sequence, so the root path is continuous. Memory is O(chunk) whatever the length. A
        sequence of at most ``chunk_top`` top codes is one chunk: exactly :meth:`decode`.

        Parameters
        ----------
        top_codes : array-like [shape=(n,)], int
        bottom_codes : array-like [shape=(m,)], int, with ``n == ceil(m / 4)``
        start : np.ndarray [shape=(3,)], optional
            Root position of the first frame, metres. If omitted the root starts at x = z = 0
            and the dance is lifted so its lowest joint touches the floor (y = 0).
        n_frames : int, optional
            Frames to return (at most 16n); default 4m.
        chunk_top : int
            Top codes decoded per chunk (256 = 68 s at 60 fps).
        margin_top : int
            Top codes of context decoded on each side of a chunk and dropped (8 = 2.1 s). On
            the bundled tokenizer a margin of 1 already gives the one-piece joints to float32
            rounding (< 4e-6 m over an hour; 0 leaves seams of 16-32 cm; docs/tokenizer.md);
            8 leaves room for the wider reach of deeper decoders.
        detail_codes : array-like [shape=(m, L')], int, optional
            As :meth:`decode` (filled in chunk by chunk, with the same margins).

        Returns
        -------
        np.ndarray [shape=(T, 24, 3)], float32
            Joints, metres.

        Raises
        ------
        ValueError
            Codes outside the codebooks, top and bottom codes of mismatched lengths, or
            ``n_frames``, ``chunk_top``, ``margin_top`` out of range.
        """
        top, bottom, detail = self._check_codes(top_codes, bottom_codes, detail_codes)
        if chunk_top < 1 or margin_top < 0:
            raise ValueError(f"decode_chunked: need chunk_top >= 1 and margin_top >= 0, got "
                             f"{chunk_top} and {margin_top}")
        n_top = len(top)
        T = n_frames or BOTTOM_RATE * len(bottom)
        if not 1 <= T <= TOP_RATE * n_top:
            raise ValueError(f"decode_chunked: n_frames must be in 1..{TOP_RATE * n_top}, "
                             f"got {T}")
        bottom = _pad_to(bottom, CODE_RATIO * n_top)
        if detail is not None:
            detail = _pad_to(detail, CODE_RATIO * n_top)
        dev = self._device()
        rel_parts, vel_parts = [], []
        for a in range(0, n_top, chunk_top):
            b = min(n_top, a + chunk_top)
            lo, hi = max(0, a - margin_top), min(n_top, b + margin_top)
            t_c, b_c = top[lo:hi], bottom[CODE_RATIO * lo:CODE_RATIO * hi]
            d_c = self._details_for(t_c, b_c, None if detail is None
                                    else detail[CODE_RATIO * lo:CODE_RATIO * hi])
            rel, vel = self.model.decode(
                torch.as_tensor(t_c[None], device=dev), torch.as_tensor(b_c[None], device=dev),
                None if d_c is None else torch.as_tensor(d_c[None], device=dev))
            keep = slice(TOP_RATE * (a - lo), TOP_RATE * (b - lo))  # the chunk without margins
            rel_parts.append(rel[0, keep].cpu().numpy())
            vel_parts.append(vel[0, keep].cpu().numpy())
        return self._integrate(np.concatenate(rel_parts)[:T], np.concatenate(vel_parts)[:T],
                               start)

    def _integrate(self, rel: np.ndarray, vel: np.ndarray, start: Any) -> np.ndarray:
        rel = rel.reshape(len(rel), self.config.num_joints, 3).astype(np.float32)
        joints = from_root_relative(rel, vel, start, fps=self.fps)
        if start is None:
            joints[..., 1] -= joints[..., 1].min()
        return joints.astype(np.float32)

    def decode_top(self, top_codes: Any, start: np.ndarray | None = None,
                   n_frames: int | None = None) -> np.ndarray:
        """Joints from the top codes alone (the coarse motion; the bottom half of e_q zero,
        as in training stage 1).

        Parameters
        ----------
        top_codes : array-like [shape=(n,)], int
        start, n_frames
            As in :meth:`decode`; default ``16 n`` frames.

        Returns
        -------
        np.ndarray [shape=(T, 24, 3)], float32
        """
        if self.levels == 1:
            raise ValueError("a single-level tokenizer has no top codes to decode")
        top = np.asarray(top_codes).astype(np.int64, casting="unsafe").ravel()
        if len(top) == 0 or top.min() < 0 or top.max() >= self.k_top:
            raise ValueError(f"decode_top: need top codes in 0..{self.k_top - 1}")
        rel, vel = self.model.decode_top_only(torch.as_tensor(top[None], device=self._device()))
        T = n_frames or TOP_RATE * len(top)
        if not 1 <= T <= TOP_RATE * len(top):
            raise ValueError(f"decode_top: n_frames must be in 1..{TOP_RATE * len(top)}, got {T}")
        return self._integrate(rel[0, :T].cpu().numpy(), vel[0, :T].cpu().numpy(), start)

    def codebook(self, level: str) -> np.ndarray:
        """The code vectors of one level, (K, code_dim); a single-level tokenizer's top
        "codebook" is one zero vector (its top codes are all 0)."""
        if level not in ("top", "bottom"):
            raise ValueError(f"level must be 'top' or 'bottom', got {level!r}")
        if level == "top" and self.levels == 1:
            return np.zeros((1, self.model.vq_bottom.dim), dtype=np.float32)
        vq = self.model.vq_top if level == "top" else self.model.vq_bottom
        return vq.codebook.detach().cpu().numpy().copy()

    def reconstruct(self, joints: Any) -> np.ndarray:
        """Encode then decode a clip, starting from its own first root position."""
        arr = self._prepare(joints, "joints")
        top, bottom, detail = self.encode(arr, details=True)
        return self.decode(top, bottom, start=arr[0, 0], n_frames=len(arr), detail_codes=detail)

    def root_velocity(self, top_codes: Any, bottom_codes: Any,
                      detail_codes: Any = None) -> np.ndarray:
        """The velocity decoder's root velocity (4m, 3), m/s, for one code sequence
        (details as :meth:`decode`)."""
        top, bottom, detail = self._check_codes(top_codes, bottom_codes, detail_codes)
        n = len(top)
        dev = self._device()
        bottom = _pad_to(bottom, CODE_RATIO * n)
        d = self._details_for(top, bottom, detail)
        _, vel = self.model.decode(torch.as_tensor(top[None], device=dev),
                                   torch.as_tensor(bottom[None], device=dev),
                                   None if d is None else torch.as_tensor(d[None], device=dev))
        return vel[0, :BOTTOM_RATE * len(bottom)].cpu().numpy()

    def decode_code(self, level: str, code: int, context: int | None = None) -> np.ndarray:
        """What one code means: the root-relative poses it decodes to.

        A constant sequence of the code is decoded and the frames of one code in the middle
        are returned (away from the edges of the convolutions).

        Parameters
        ----------
        level : {'top', 'bottom'}
        code : int
        context : int, optional
            For a bottom code, the top code decoded with it; default the top code it occurs
            with most often in the training data.

        Returns
        -------
        np.ndarray [shape=(16, 24, 3) for top, (4, 24, 3) for bottom]
            Root-relative joints, metres (root at the origin). A top code is drawn with the
            stage-1 decoder, which sees only top codes: the coarse motion it stands for.
        """
        k = {"top": self.k_top, "bottom": self.k_bottom}.get(level)
        if k is None:
            raise ValueError(f"level must be 'top' or 'bottom', got {level!r}")
        if level == "top" and self.levels == 1:
            raise ValueError("a single-level tokenizer has no top codes to draw")
        if not 0 <= int(code) < k:
            raise ValueError(f"{level} code must be in 0..{k - 1}, got {code}")
        # Four top codes decoded (64 frames); keep the frames of one code centred on the middle.
        n, dev = 4, self._device()
        centre = n * TOP_RATE // 2
        if level == "top":
            rel, _ = self.model.decode_top_only(torch.full((1, n), int(code), device=dev))
            mid = rel[0, centre - TOP_RATE // 2:centre + TOP_RATE // 2]
        else:
            ctx = int(self.model.bottom_context[int(code)]) if context is None else int(context)
            rel, _ = self.model.decode(torch.full((1, n), ctx, device=dev),
                                       torch.full((1, CODE_RATIO * n), int(code), device=dev))
            mid = rel[0, centre - BOTTOM_RATE // 2:centre + BOTTOM_RATE // 2]
        return mid.cpu().numpy().reshape(len(mid), self.config.num_joints, 3)

    def code_usage(self, clips: Sequence[Any]) -> dict[str, dict[str, float]]:
        """:func:`code_usage` of the top and bottom codes of some clips."""
        codes = self.encode_many(clips)
        out = {"bottom": code_usage(np.concatenate([b for _, b in codes]), self.k_bottom)}
        if self.levels == 2:
            out["top"] = code_usage(np.concatenate([t for t, _ in codes]), self.k_top)
        return out

    @torch.no_grad()
    def set_bottom_context(self, clips: Sequence[Any]) -> None:
        """Record, for every bottom code, the top code it occurs with most often in ``clips``
        (used by :meth:`decode_code`)."""
        if self.levels == 1:
            return
        pairs = np.zeros((self.k_bottom, self.k_top), dtype=np.int64)
        for t, b in self.encode_many(clips):
            np.add.at(pairs, (b, np.repeat(t, CODE_RATIO)[:len(b)]), 1)
        self.model.bottom_context.copy_(torch.as_tensor(pairs.argmax(1)))

    # -- files -------------------------------------------------------------------------------
    def save(self, folder: str | Path, ema_state: bool = True, half: bool = False) -> Path:
        """Write ``folder/tokenizer.pt`` atomically (config, statistics and weights).

        ``ema_state=False`` leaves out the codebooks' EMA counts and sums, which only
        training updates (encoding and decoding read the codebook itself): 11 % smaller for
        K_bottom = 1024 (the shipped salsa bundle); :meth:`load` fills them back in.
        ``half=True`` stores every float tensor of 1,024 values or more (weights, codebooks)
        as float16: half the file; :meth:`load` reads them back as float32 (the shipped salsa
        bundle's held-out MPJPE moves by less than 0.05 cm, tests/test_tokenizer_details.py).
        """
        from .. import __version__
        state = {k: v.detach().cpu() for k, v in self.model.state_dict().items()
                 if ema_state or not k.endswith(_EMA_KEYS)}
        if half:
            state = {k: v.half() if v.is_floating_point() and v.numel() >= 1024 else v
                     for k, v in state.items()}
        return save_checkpoint(Path(folder) / CHECKPOINT_FILE, CHECKPOINT_KIND, self.config,
                               {"model": state}, {"rdkit_dance": __version__})

    @classmethod
    def load(cls, path: str | Path, map_location: str = "cpu") -> "Tokenizer":
        """Read a tokenizer saved by :meth:`save` (a folder or the ``.pt`` file itself).

        Raises
        ------
        CheckpointError
            Missing or corrupt file, another kind of checkpoint, another version, or weights
            that do not fit the stored config.
        """
        path = Path(path)
        file = path / CHECKPOINT_FILE if path.is_dir() else path
        config, state, _ = load_checkpoint(file, CHECKPOINT_KIND, TokenizerConfig, map_location)
        model = MotionVQVAE(config)
        if not isinstance(state, dict) or not isinstance(state.get("model"), dict):
            raise CheckpointError(f"{file}: no model weights in the checkpoint")
        for name in ("detail_table_ids", "detail_table_codes"):   # sized by the corpus
            t = state["model"].get(name)
            if hasattr(model, name) and isinstance(t, torch.Tensor):
                setattr(model, name, torch.empty_like(t, dtype=torch.int32))
        try:
            result = model.load_state_dict(state["model"], strict=False)
        except RuntimeError as exc:  # a tensor of the wrong shape
            lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
            raise CheckpointError(f"{file}: weights do not fit its config "
                                  f"({lines[1] if len(lines) > 1 else lines[0]})") from None
        # Tokenizers saved before the stage-1 decoder was kept lack only that copy: they
        # load, and decode the top codes alone with D (coarser galleries; retrain to fix).
        optional = ("dec_top_motion.", "dec_top_vel.", "top_decoder_saved",
                    "detail_table_")
        missing = [k for k in result.missing_keys
                   if not k.startswith(optional) and not k.endswith(_EMA_KEYS)]
        if any(k.endswith(_EMA_KEYS) for k in result.missing_keys):
            with torch.no_grad():  # saved without them (save(ema_state=False)): as if fresh
                for vq in (m for m in model.modules() if hasattr(m, "ema_sum")):
                    vq.ema_sum.copy_(vq.codebook)
                    vq.ema_count.fill_(1.0)
        bad = []
        for what, keys in (("missing", missing), ("unexpected", result.unexpected_keys)):
            if keys:
                bad.append(f"{len(keys)} {what} tensors, e.g. {keys[0]!r}")
        if bad:
            raise CheckpointError(f"{file}: weights do not fit its config ({'; '.join(bad)}); "
                                  f"written by another version of rdkit_dance? Retrain it")
        return cls(model.to(map_location))
