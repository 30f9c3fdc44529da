"""``rdkit-dance beats``: print the beats of a music file.

Only the parser is built at import time; the command imports the tracker when it runs, so
``rdkit-dance --help`` stays light.
"""
from __future__ import annotations

import json
from typing import Any

__all__ = ["register_cli"]


def _cmd_beats(args: Any) -> int:
    from .music import load_music
    m = load_music(args.music, sr=args.sr, fps=args.fps, max_duration=args.max_duration,
                   allow_no_beats=args.allow_no_beats, keep_audio=0)
    if args.json:
        print(json.dumps(m.to_json()))
        return 0
    print(f"# {m.path}: {m.duration:.2f} s, tempo {m.tempo:.1f} BPM, {m.n_beats} beats")
    print("# time_s  frame")
    for t, f in zip(m.beat_times, m.beat_frames):
        print(f"{t:.3f}  {f}")
    return 0


def register_cli(sub: Any) -> None:
    """Add ``rdkit-dance beats MUSIC [--json]``."""
    p = sub.add_parser("beats", help="print the beat times and tempo of a music file",
                       description="Find the beats of a music file (wav, mp3, ogg, flac, ...) "
                                   "and print them: seconds and 60 fps motion frames.")
    p.add_argument("music", help="audio file")
    p.add_argument("--json", action="store_true", help="print one JSON object instead")
    p.add_argument("--sr", type=int, default=22050, help="analysis sample rate, Hz")
    p.add_argument("--fps", type=float, default=60.0, help="motion frame rate for frames")
    p.add_argument("--max-duration", type=float, default=None,
                   help="use only the first this many seconds")
    p.add_argument("--allow-no-beats", action="store_true",
                   help="print an empty list instead of failing on beatless audio")
    p.set_defaults(func=_cmd_beats)
