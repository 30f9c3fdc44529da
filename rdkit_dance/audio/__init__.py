"""Music: load any audio file, find its beats and tempo.

The pipeline starts here: music -> beats -> beat frames ``b_1..b_K`` at 60 fps, one key
motion per beat (paper section 2; ``docs/music.md``). In data-flow order:

- :mod:`.io`: :func:`load_audio` and :func:`stream_audio` read wav, flac, ogg, mp3 (and
  through ffmpeg m4a, aac, ...), any channels, any sample rate, streamed in blocks;
- :mod:`.onset`: :class:`BeatConfig` and the onset envelope (:func:`onset_envelope`);
- :mod:`.beats`: tempo and beats (:func:`beat_track`), the no-beat checks,
  :func:`beat_frames`, :func:`beat_f_measure`;
- :mod:`.music`: :class:`Music` and :func:`load_music`, which does all of it;
- :mod:`.cli`: ``rdkit-dance beats``.

Behaviour on difficult input (each one tested, messages in ``docs/music.md``): a missing,
empty, non-audio or corrupt file raises :class:`AudioError` naming the file; silence or sound
without a detectable beat raises ``AudioError("... no beat detected ...")`` unless
``allow_no_beats=True``; clips shorter than :data:`MIN_DURATION` seconds raise; long audio is
streamed and only its onset envelope kept.

``import rdkit_dance.audio`` is light: librosa, soundfile and scipy are imported inside the
functions that use them.
"""
from __future__ import annotations

from ..errors import AudioError
from .beats import (MIN_DURATION, BeatScore, beat_f_measure, beat_frames, beat_track,
                    pulse_clarity)
from .cli import register_cli
from .io import load_audio, stream_audio
from .music import Music, load_music
from .onset import BeatConfig, OnsetStream, onset_envelope

__all__ = ["AudioError", "BeatConfig", "BeatScore", "Music", "load_audio", "load_music",
           "beat_track", "beat_frames", "beat_f_measure", "onset_envelope", "pulse_clarity",
           "MIN_DURATION", "register_cli", "stream_audio", "OnsetStream"]
