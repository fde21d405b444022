"""The whole job in one place: the order of the stages, as in DESIGN.md's data-flow picture.

    text ─frontend─> Utterance ─timing─> Timeline ─trajectory─> Trajectories
    Trajectories ─model─> Shapes ─collision─> Shapes ─epg─> EPG frames
    Timeline ─audio─> waveform

The order matters: audio and picture both come from the one Timeline, so they cannot drift; the
collision stage must run before EPG because contacts are read off the corrected surface.
Rendering lives in :mod:`render` (``synth`` never imports moderngl); :meth:`Result.write_video`
reaches it lazily.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from synth.errors import IntraoralError
from synth.types import FRAME_RATE_HZ, EpgFrames, Shapes, Timeline, Trajectories, Utterance

VOICES = ("articulatory", "formant", "espeak")
DEFAULT_VOICE = "articulatory"
"""The voice of synth/audio/demo/batch when none is named: the articulatory voice, whose sound follows
the tract the video shows, and as intelligible as the formant voice (benchmarks/bench_intelligibility.py,
70 sentences x 3 seeds: WER 79.3 % against 79.6 %, CER 43.1 % against 44.7 %; espeak 71.4 %)."""
DEFAULT_SAMPLE_RATE_HZ = 22050
AUDIO_TIMING_TOLERANCE = 0.05
"""Largest relative disagreement allowed between external audio and its timing file."""


class Result:
    """Everything one synthesis produced, each stage's output kept for inspection.

    ``audio`` [shape=(n_samples,)] float32 at ``sample_rate`` Hz (an array, or a
    :class:`synth.audio.SampleFile` read in blocks), or ``None`` for a silent result. ``shapes``
    and ``epg`` are made from ``trajectories`` on first use and then kept; :meth:`shape_chunks` and
    :meth:`write_video` make them chunk by chunk instead, so that a long utterance never holds
    them whole.
    """

    def __init__(self, trajectories: Trajectories, shapes: Shapes | None = None, epg: EpgFrames | None = None,
                 model=None, timeline: Timeline | None = None, utterance: Utterance | None = None,
                 audio=None, sample_rate: int | None = None, warnings: list[str] | None = None,
                 collisions: str = "grid"):
        self.trajectories, self.model, self.timeline, self.utterance = trajectories, model, timeline, utterance
        self.audio, self.sample_rate, self.collisions = audio, sample_rate, collisions
        self.warnings = list(warnings or [])
        self._shapes, self._epg = shapes, epg
        self._tract = None

    @property
    def shapes(self) -> Shapes:
        """Collision-corrected tongue shapes of every frame (made on first use)."""
        if self._shapes is None:
            self._make_whole()
        return self._shapes

    @shapes.setter
    def shapes(self, value: Shapes) -> None:
        self._shapes = value

    @property
    def epg(self) -> EpgFrames:
        """Virtual EPG of every frame (made on first use; the shapes are then not kept)."""
        if self._epg is None:
            if self._shapes is not None:
                from synth.epg import virtual_epg

                self._epg = virtual_epg(self.model, self._shapes)
            else:  # only the vertices the contact test reads are deformed
                from synth.stream import epg_chunks, join_epg

                self._epg = join_epg(list(epg_chunks(self.model, self.trajectories, collisions=self.collisions)))
        return self._epg

    @epg.setter
    def epg(self, value: EpgFrames) -> None:
        self._epg = value

    def _make_whole(self) -> None:
        from synth.limits import check_shape_frames
        from synth.stream import concatenate

        check_shape_frames(self.trajectories.n_frames / FRAME_RATE_HZ, "the utterance")  # ~10 kB per frame

        shapes, epg = concatenate(self.shape_chunks())
        if self._shapes is None:
            self._shapes = shapes
        if self._epg is None:
            self._epg = epg

    def shape_chunks(self):
        """``(shapes, epg)`` in consecutive chunks of frames (see :func:`synth.stream.shape_chunks`);
        the ones in memory as one chunk when they were made or given already."""
        if self._shapes is not None and self._epg is not None:
            yield self._shapes, self._epg
            return
        from synth.stream import shape_chunks

        yield from shape_chunks(self.model, self.trajectories, collisions=self.collisions)

    @property
    def tract(self):
        """Lips and velum of every frame (:class:`synth.anatomy.TractShapes`, made on first use), or
        ``None`` when the model has none."""
        from synth.anatomy import has_tract, tract_shapes

        if self._tract is None and has_tract(self.model):
            self._tract = tract_shapes(self.model, self.shapes)
        return self._tract

    @property
    def duration_s(self) -> float:
        """Length of the result in seconds: the audio's when there is audio, else the timeline's."""
        if self.audio is not None and self.sample_rate:
            return len(self.audio) / float(self.sample_rate)
        if self.timeline is not None and self.timeline.phones:
            return self.timeline.duration_s
        return self.trajectories.n_frames / FRAME_RATE_HZ

    def write_video(self, path: str | os.PathLike, **options) -> None:
        """Render the tongue inside the mouth with the audio to an MP4 (H.264 + AAC) at ``path``.

        Options are those of :func:`render.video.write_result_video` (view, size, fps, msaa,
        background, progress, frames_dir).
        """
        from render.video import write_result_video

        write_result_video(self, path, **options)


def _load_model(model):
    from synth.model import load_model

    if model is None or isinstance(model, (str, os.PathLike)):
        return load_model(model)
    return model


def synthesise(text: str, *, user_lexicons: Sequence[str | os.PathLike] = (), rate: float = 1.0,
               voice: str = DEFAULT_VOICE, model=None, sample_rate: int = DEFAULT_SAMPLE_RATE_HZ,
               collisions: str = "grid", audio_in_file: bool = False, rules=None) -> Result:
    """Swedish text -> :class:`Result` (utterance, timeline, trajectories, shapes, EPG and audio).

    ``rate`` scales the speaking rate (2 = twice as fast); ``voice`` is ``articulatory`` (built in, the
    sound computed from the vocal tract's shape), ``formant`` (built in, per-phone formant rules) or
    ``espeak`` (espeak-ng's own voice, whose phone events then become the timeline); ``model`` is a
    TongueModel, a model file path, or ``None`` for the shipped speaker. ``audio_in_file`` keeps the
    built-in voice's samples in a temporary file (a :class:`synth.audio.SampleFile`), not in memory.
    ``rules`` is the :class:`rules.ruleset.RuleSet` of every stage (``None``: the shipped rules).
    """
    from rules.ruleset import resolve
    from synth.frontend import analyse

    rules = resolve(rules)

    if voice not in VOICES:
        raise IntraoralError(f"unknown voice {voice!r}: expected one of {', '.join(VOICES)}")
    if not rate > 0:
        raise IntraoralError(f"--rate must be a positive number, got {rate}")
    if voice == "espeak":
        from synth.espeak_voice import espeak_words_per_minute

        espeak_words_per_minute(rate)  # a rate espeak-ng cannot speak fails before any work
    utterance = analyse(text, user_lexicons=user_lexicons, rules=rules)
    if voice == "espeak":
        from synth.espeak_voice import espeak_voice

        audio, sample_rate, timeline = espeak_voice(text, rate=rate)
    else:
        from synth.timing import build_timeline

        timeline = build_timeline(utterance, rate=rate, rules=rules)
        audio = _voice_audio(timeline, sample_rate, audio_in_file, voice, rules)
    result = result_from_timeline(timeline, audio, sample_rate, model=model, collisions=collisions, rules=rules)
    result.utterance = utterance
    return result


INPUTS = ("text", "timing", "trajectories")
"""What a command can be given: text (TEXT, ``-`` or ``--text-file``), a phone timing file, a
trajectory file."""
_INPUT_NAMES = {"text": "TEXT", "timing": "--timing FILE", "trajectories": "--trajectories FILE"}


def check_inputs(*, text: bool, timing=None, trajectories=None, audio=None, rate: float = 1.0,
                 voice: str | None = None, file_voices: Sequence[str] = ("articulatory", "formant"),
                 accepts: Sequence[str] = INPUTS) -> str:
    """Which input one command got (``"text"``, ``"timing"`` or ``"trajectories"``), after checking
    the combination: the one check of TEXT / --timing / --trajectories / --audio / --rate / --voice
    for every command.

    ``text``: whether TEXT, ``-`` or ``--text-file`` was given (decided before any text is read);
    ``timing``, ``trajectories``, ``audio``: the files given (``None``: not given); ``accepts``: the
    inputs the command takes. Raises :class:`IntraoralError` for several inputs or none, ``audio``
    without ``timing``, a ``rate`` outside 0.2..5 or other than 1 with a file (its times are its own),
    or with a timing file a ``voice`` not in ``file_voices`` (espeak makes its own timing).
    """
    from synth.timing import check_rate

    check_rate(rate)
    given = [kind for kind, present in (("text", text), ("timing", timing is not None),
                                        ("trajectories", trajectories is not None)) if present]
    if len(given) > 1:
        if len(given) == 2:
            raise IntraoralError(f"give either {_INPUT_NAMES[given[0]]} or {_INPUT_NAMES[given[1]]}, not both")
        raise IntraoralError("give either TEXT, --timing FILE or --trajectories FILE, not several")
    if audio is not None and timing is None:
        raise IntraoralError("--audio needs --timing FILE (the phone timing of that audio)")
    if not given:
        names = ["TEXT, '-'", "--text-file FILE"] + [_INPUT_NAMES[k] for k in accepts if k != "text"]
        raise IntraoralError(f"no input: pass {', '.join(names[:-1])} or {names[-1]}")
    kind = given[0]
    if kind not in accepts:
        raise IntraoralError(f"{_INPUT_NAMES[kind]}: this command takes {' or '.join(_INPUT_NAMES[k] for k in accepts)}")
    if kind == "timing" and voice is not None and voice not in file_voices:
        if voice == "espeak":
            raise IntraoralError("--voice espeak applies to TEXT: espeak-ng makes its own timing, so --timing "
                                 "works with the built-in voices only")
        raise IntraoralError(f"--voice {voice} applies to TEXT; with --timing FILE the voice is "
                             f"{' or '.join(file_voices)}")
    if kind != "text" and rate != 1.0:  # it would silently do nothing
        raise IntraoralError(f"--rate applies to TEXT; with {_INPUT_NAMES[kind]} the times are the file's own")
    return kind


def timeline_from_input(text: str | None = None, *, timing: str | os.PathLike | None = None, rate: float = 1.0,
                        user_lexicons: Sequence[str | os.PathLike] = (), rules=None,
                        phone_map: str | os.PathLike | None = None, strict_phones: bool = False) -> Timeline:
    """The Timeline of what a user gave: ``text`` (through the front end and the duration rules of
    ``rules``, a RuleSet; ``None``: shipped) or a ``timing`` file (.json, .TextGrid, .pho; its times
    are its own). The one place where TEXT / --text-file / --timing / --rate become a timeline.

    ``rate`` scales the speaking rate of text (0.2..5); with a timing file it must stay 1.
    ``phone_map`` and ``strict_phones`` as for :func:`synth.formats.read_timeline`. Raises
    :class:`IntraoralError` for both inputs or none, a rate that would do nothing, or bad input.
    """
    if check_inputs(text=text is not None, timing=timing, rate=rate, accepts=("text", "timing")) == "timing":
        from synth.formats import read_timeline

        return read_timeline(timing, phone_map=phone_map, strict_phones=strict_phones, rules=rules)
    from rules.ruleset import resolve
    from synth.frontend import analyse
    from synth.limits import check_utterance_duration
    from synth.timing import build_timeline

    rules = resolve(rules)
    utterance = analyse(text, user_lexicons=user_lexicons, rules=rules)
    return check_utterance_duration(build_timeline(utterance, rate=rate, rules=rules))


def result_from_timeline(timeline: Timeline, audio: np.ndarray | None = None, sample_rate: int | None = None,
                         *, model=None, collisions: str = "grid", rules=None) -> Result:
    """Timed phones (e.g. another TTS's TextGrid) plus optional audio -> :class:`Result`; the
    trajectory rules are those of ``rules`` (a RuleSet; ``None``: shipped).

    When audio is given its length is the result's length: it must agree with the timeline's
    duration within 5 %, and the trajectories are extended (holding the last frame) or cut to it.
    """
    from synth.trajectory import build_trajectories

    timeline.check()
    if audio is not None:
        check_audio_matches_timing(len(audio) / float(sample_rate), timeline.duration_s)
    trajectories = build_trajectories(timeline, rules=rules)
    trajectories.timeline = timeline
    result = result_from_trajectories(trajectories, audio, sample_rate, model=model, collisions=collisions)
    result.timeline = timeline
    return result


def result_from_trajectories(trajectories: Trajectories, audio: np.ndarray | None = None,
                             sample_rate: int | None = None, *, model=None, collisions: str = "grid") -> Result:
    """Articulatory trajectories (e.g. a CSV) plus optional audio -> :class:`Result`.

    The activations are checked here, whole; shapes and EPG are made when first asked for (all at
    once through ``result.shapes`` / ``result.epg``, or chunk by chunk by ``write_video``).
    """
    from synth.collision import check_collision_method
    from synth.formats import at_frame_rate
    from synth.model import check_activations

    model = _load_model(model)
    trajectories = at_frame_rate(trajectories)  # frame counts below mean 1/100 s each
    if audio is not None:
        if not sample_rate or sample_rate <= 0:
            raise IntraoralError("audio given without a valid sample rate")
        trajectories = fit_to_duration(trajectories, len(audio) / float(sample_rate))
    from synth.model import limit_to_ranges

    # one range warning for the whole utterance here; the chunks are then limited silently
    limit_to_ranges(model, check_activations(trajectories, model), trajectories.times_s)
    check_collision_method(collisions)
    return Result(trajectories=trajectories, model=model, timeline=trajectories.timeline, audio=audio,
                  sample_rate=sample_rate, collisions=collisions)


def check_audio_matches_timing(audio_s: float, timing_s: float, tolerance: float = AUDIO_TIMING_TOLERANCE) -> None:
    """Raise :class:`IntraoralError` when audio and timing lengths (s) differ by more than ``tolerance``."""
    if timing_s <= 0:
        raise IntraoralError("the timing has no phones (zero duration)")
    if audio_s <= 0:
        raise IntraoralError("the audio is empty (zero samples)")
    if abs(audio_s - timing_s) > tolerance * timing_s:
        raise IntraoralError(f"audio lasts {audio_s:.3f} s but the timing {timing_s:.3f} s: they differ by more "
                             f"than {tolerance:.0%}; is it the right pair of files?")


def fit_to_duration(trajectories: Trajectories, duration_s: float) -> Trajectories:
    """Trajectories covering exactly ``duration_s`` at 100 Hz: extra frames hold the last value."""
    n_frames = max(1, int(round(duration_s * FRAME_RATE_HZ)))
    values = trajectories.values
    if values.shape[0] >= n_frames:
        values = values[:n_frames]
    else:
        hold = np.repeat(values[-1:], n_frames - values.shape[0], axis=0)
        values = np.concatenate([values, hold], axis=0)
    times = np.arange(n_frames) / FRAME_RATE_HZ
    return trajectories.with_frames(times, values)


def _voice_audio(timeline: Timeline, sample_rate: int, in_file: bool, voice: str = DEFAULT_VOICE, rules=None):
    """A built-in voice's samples of ``timeline``: an array, or with ``in_file`` a SampleFile."""
    from synth.audio import voice_file_function, voice_function

    return (voice_file_function(voice) if in_file else voice_function(voice))(timeline, sample_rate=sample_rate,
                                                                              rules=rules)


def result_from_files(timing_path: str | os.PathLike, audio_path: str | os.PathLike | None = None, *,
                      model=None, collisions: str = "grid", phone_map: str | os.PathLike | None = None,
                      strict_phones: bool = False, audio_in_file: bool = False, rules=None) -> Result:
    """An integrator's own TTS output: phone timing file + WAV/FLAC -> :class:`Result`.

    Without ``audio_path`` the built-in articulatory voice speaks the timing (as ``intraoral audio
    --timing`` does), so the video is never silent by accident. ``phone_map`` and ``strict_phones``
    as for :func:`synth.formats.read_timeline`; ``audio_in_file`` as for :func:`synthesise`.
    """
    from synth.formats import read_timeline

    if audio_path is not None:
        from synth.audio import read_audio

        audio, sample_rate = read_audio(audio_path)
        # word timings (a recogniser's) end at the last word: their closing pause runs to the audio's end
        timeline = read_timeline(timing_path, phone_map=phone_map, strict_phones=strict_phones,
                                 audio_s=len(audio) / float(sample_rate), rules=rules)
    else:
        timeline = read_timeline(timing_path, phone_map=phone_map, strict_phones=strict_phones, rules=rules)
        sample_rate = DEFAULT_SAMPLE_RATE_HZ
        audio = _voice_audio(timeline, sample_rate, audio_in_file, DEFAULT_VOICE, rules)
    return result_from_timeline(timeline, audio, sample_rate, model=model, collisions=collisions, rules=rules)
