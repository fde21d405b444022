"""The ``espeak`` voice: espeak-ng's own Swedish voice through libespeak-ng (ctypes), with its timeline.

espeak-ng is initialised in synchronous mode with phoneme events, so one synthesis call hands back the
audio and, for every phone, the sample where it starts. Those positions become the
:class:`~synth.types.Timeline` that drives the picture, so sound and tongue cannot drift apart.
espeak's phoneme mnemonics are mapped to the phone set through the ``espeak`` column of
``rules/symbols.tsv``; its stress marks give the syllables' stress.

The library comes from the ``espeakng-loader`` wheel (library and data), else from a system
libespeak-ng; without either, :class:`~synth.errors.MissingDependencyError`.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import re
import threading
import warnings
from dataclasses import dataclass

import numpy as np

from synth.errors import IntraoralError, MissingDependencyError
from synth.phoneset import PAUSE, features
from synth.types import TimedPhone, TimedSyllable, TimedWord, Timeline

# speak_lib.h constants
_AUDIO_OUTPUT_SYNCHRONOUS = 2
_INITIALIZE_PHONEME_EVENTS = 0x0001
_POS_CHARACTER = 1
_CHARS_UTF8 = 1
_EVENT_LIST_TERMINATED = 0
_EVENT_WORD = 1
_EVENT_PHONEME = 7
_STRESS = {"'": 1, ",": 2}
_MARKER = re.compile(r"\(\w*\)|[;|]+")  # language switches "(en)" and joiners: not phones
_VOICE = b"sv"
_PARAMETER_RATE = 1  # espeakRATE: words per minute
ESPEAK_DEFAULT_WPM = 175
ESPEAK_WPM_RANGE = (80, 450)  # espeakRATE_MINIMUM, espeakRATE_MAXIMUM


class _EventId(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    """espeak_EVENT (speak_lib.h)."""

    _fields_ = [
        ("type", ctypes.c_int),
        ("unique_identifier", ctypes.c_uint),
        ("text_position", ctypes.c_int),  # 1-based character position in the text
        ("length", ctypes.c_int),  # word length in characters
        ("audio_position", ctypes.c_int),  # ms from the start of synthesis
        ("sample", ctypes.c_int),  # samples from the start of synthesis
        ("user_data", ctypes.c_void_p),
        ("id", _EventId),
    ]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int, ctypes.POINTER(_Event))

_INSTALL_HINT = ("the espeak voice needs libespeak-ng: pip install espeakng-loader "
                 "(or on Debian: apt install libespeak-ng1)")


def library_candidates() -> list[tuple[str, str | None]]:
    """(library path, data path or None) pairs to try, the espeakng-loader wheel first."""
    candidates: list[tuple[str, str | None]] = []
    try:
        import espeakng_loader

        candidates.append((str(espeakng_loader.get_library_path()), str(espeakng_loader.get_data_path())))
    except Exception:  # the wheel is absent or broken: fall back to the system library
        pass
    system = ctypes.util.find_library("espeak-ng")
    if system:
        candidates.append((system, None))
    return candidates


def load_library(candidates: list[tuple[str, str | None]] | None = None) -> tuple[ctypes.CDLL, str | None]:
    """Open the first loadable libespeak-ng of ``candidates``; MissingDependencyError when none loads."""
    tried = []
    for library, data in library_candidates() if candidates is None else candidates:
        try:
            return ctypes.CDLL(library), data
        except OSError:
            tried.append(library)
    where = f" (tried {', '.join(tried)})" if tried else ""
    raise MissingDependencyError(f"{_INSTALL_HINT}{where}")


@dataclass
class _Engine:
    lib: ctypes.CDLL
    sample_rate: int
    callback: object


_engine: _Engine | None = None
_lock = threading.Lock()
_chunks: list[np.ndarray] = []
_events: list[tuple[int, int, int, int, int, bytes]] = []


def _collect(wav, n_samples, events) -> int:
    if wav and n_samples > 0:
        _chunks.append(np.ctypeslib.as_array(wav, shape=(n_samples,)).copy())
    k = 0
    while events[k].type != _EVENT_LIST_TERMINATED:
        e = events[k]
        name = bytes(e.id.string).split(b"\0", 1)[0] if e.type == _EVENT_PHONEME else b""
        _events.append((e.type, e.text_position, e.length, e.audio_position, e.sample, name))
        k += 1
    return 0


def _get_engine() -> _Engine:
    global _engine
    if _engine is not None:
        return _engine
    lib, data = load_library()
    lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    lib.espeak_Initialize.restype = ctypes.c_int
    lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
    lib.espeak_SetVoiceByName.restype = ctypes.c_int
    lib.espeak_SetSynthCallback.argtypes = [_CALLBACK]
    lib.espeak_SetSynthCallback.restype = None
    lib.espeak_Synth.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int, ctypes.c_uint,
                                 ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p]
    lib.espeak_Synth.restype = ctypes.c_int
    lib.espeak_Synchronize.restype = ctypes.c_int
    lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.espeak_SetParameter.restype = ctypes.c_int
    rate = lib.espeak_Initialize(_AUDIO_OUTPUT_SYNCHRONOUS, 0, data.encode() if data else None,
                                 _INITIALIZE_PHONEME_EVENTS)
    if rate <= 0:
        raise MissingDependencyError(f"libespeak-ng could not start (espeak_Initialize returned {rate}; "
                                     f"is its data folder {data} complete?)")
    if lib.espeak_SetVoiceByName(_VOICE) != 0:
        raise MissingDependencyError("libespeak-ng has no Swedish voice 'sv': reinstall espeakng-loader "
                                     "(or apt install espeak-ng-data)")
    callback = _CALLBACK(_collect)
    lib.espeak_SetSynthCallback(callback)
    _engine = _Engine(lib, rate, callback)
    return _engine


def phone_for_espeak(name: str, word: str = "") -> tuple[str, int] | None:
    """(phone-set symbol or ``_``, stress 0/1/2) for an espeak-ng Swedish phoneme mnemonic like ``'u-``.

    ``None`` for markers that are not phones (language switches such as ``(en)``, ``;``). A
    mnemonic not in the table falls back to its longest known prefix (``aI`` -> ``a``); with none,
    IntraoralError naming it.
    """
    from synth.formats import phone_for_label, symbol_map

    if _MARKER.fullmatch(name):
        return None
    stress = 0
    core = name
    while core and core[0] in _STRESS:
        mark = _STRESS[core[0]]
        stress = 1 if 1 in (stress, mark) else mark
        core = core[1:]
    if not core:
        return PAUSE, 0
    table = symbol_map().espeak
    for candidate in (core, core.rstrip(":;.-/#")):
        if candidate in table:
            return table[candidate], stress
    try:
        return phone_for_label(core), stress
    except IntraoralError:
        pass
    for size in range(len(core) - 1, 0, -1):
        if core[:size] in table:
            return table[core[:size]], stress
    in_word = f" in the word {word!r}" if word else ""
    raise IntraoralError(f"espeak phoneme {name!r}{in_word} has no counterpart in the phone set: "
                         f"add it to the espeak column of rules/symbols.tsv")


def espeak_words_per_minute(rate: float) -> int:
    """espeak-ng's speaking rate (words/min) for the speaking-rate factor ``rate`` (1 = its default
    175 words/min, 2 = twice as fast); IntraoralError outside espeak-ng's 80..450 words/min."""
    low, high = ESPEAK_WPM_RANGE
    wpm = round(ESPEAK_DEFAULT_WPM * float(rate)) if np.isfinite(rate) else 0
    if not low <= wpm <= high:
        raise IntraoralError(f"rate {rate:g}: the espeak voice speaks at rates between "
                             f"{low / ESPEAK_DEFAULT_WPM:.2f} and {high / ESPEAK_DEFAULT_WPM:.2f} "
                             f"({low}..{high} words per minute)")
    return wpm


def espeak_voice(text: str, *, rate: float = 1.0) -> tuple[np.ndarray, int, Timeline]:
    """Synthesise Swedish ``text`` with espeak-ng: (samples [shape=(n,)] float32 mono in [-1, 1],
    sample rate in Hz, the Timeline of its phones in seconds).

    ``rate`` scales espeak-ng's speaking rate (1 = 175 words/min; see :func:`espeak_words_per_minute`).
    Every phone starts at the sample of espeak's phoneme event and ends where the next starts; the
    silence before the first phone and between phrases are pauses ``_``; the timeline ends where the
    audio ends. Words come from espeak's word events, syllables from its stress marks and vowels.
    """
    if text is None or not text.strip():
        raise IntraoralError("no text given: the espeak voice needs Swedish text")
    words_per_minute = espeak_words_per_minute(rate)
    with _lock:
        engine = _get_engine()
        engine.lib.espeak_SetParameter(_PARAMETER_RATE, words_per_minute, 0)
        _chunks.clear()
        _events.clear()
        data = text.encode("utf-8")
        status = engine.lib.espeak_Synth(data, len(data) + 1, 0, _POS_CHARACTER, 0, _CHARS_UTF8, None, None)
        engine.lib.espeak_Synchronize()
        if status != 0:
            raise IntraoralError(f"espeak-ng could not synthesise the text (status {status})")
        chunks, events = list(_chunks), list(_events)
        _chunks.clear()
        _events.clear()
    pcm = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int16)
    samples = (pcm.astype(np.float32) / 32768.0).astype(np.float32)
    timeline = _timeline_from_events(text, events, pcm.shape[0], engine.sample_rate)
    return samples, engine.sample_rate, timeline


def _timeline_from_events(text: str, events, n_samples: int, rate: int) -> Timeline:
    """Phoneme and word events -> a contiguous Timeline over [0, n_samples / rate] s."""
    from synth.formats import syllabify

    marks: list[tuple[int, str, int, int | None]] = []  # (sample, phone, stress, word index)
    words: list[str] = []
    current_word: int | None = None
    for kind, text_position, length, audio_ms, sample, name in events:
        if kind == _EVENT_WORD:
            start = max(text_position - 1, 0)
            words.append(text[start:start + max(length, 0)])
            current_word = len(words) - 1
        elif kind == _EVENT_PHONEME:
            position = sample if 0 <= sample <= n_samples else round(audio_ms * rate / 1000)
            word = words[current_word] if current_word is not None else ""
            mnemonic = name.decode("utf-8", "replace")
            try:
                mapped = phone_for_espeak(mnemonic, word)
            except IntraoralError as exc:
                warnings.warn(f"{exc}; merged into the previous phone", stacklevel=3)
                mapped = None
            if mapped is None:  # not a phone: the previous phone lasts until the next one
                continue
            phone, stress = mapped
            marks.append((min(max(position, 0), n_samples), phone, stress,
                          None if phone == PAUSE else current_word))
    # contiguous phones: each ends where the next starts; silence before the first is a pause
    bounds = np.maximum.accumulate(np.array([m[0] for m in marks] + [n_samples], dtype=np.int64))
    phones: list[tuple[int, int, str, int, int | None]] = []
    if marks and bounds[0] > 0:
        phones.append((0, int(bounds[0]), PAUSE, 0, None))
    for k, (_, phone, stress, word) in enumerate(marks):
        start, end = int(bounds[k]), int(bounds[k + 1])
        if end <= start:
            continue
        if phone == PAUSE and phones and phones[-1][2] == PAUSE:
            phones[-1] = (phones[-1][0], end, PAUSE, 0, None)
            continue
        phones.append((start, end, phone, stress, word))
    if not phones or phones[-1][1] < n_samples:
        begin = phones[-1][1] if phones else 0
        if n_samples > begin:
            phones.append((begin, n_samples, PAUSE, 0, None))

    members_of: dict[int, list[int]] = {}
    for k, p in enumerate(phones):
        if p[4] is not None:
            members_of.setdefault(p[4], []).append(k)
    renumber = {old: new for new, old in enumerate(sorted(members_of))}
    timed_words = []
    timed_syllables: list[TimedSyllable] = []
    syllable_of: dict[int, int] = {}
    for old, members in sorted(members_of.items()):
        w = renumber[old]
        timed_words.append(TimedWord(words[old], phones[members[0]][0] / rate, phones[members[-1]][1] / rate))
        numbers = syllabify([phones[k][2] for k in members])
        base = len(timed_syllables)
        for n in range(max(numbers) + 1):
            ks = [k for k, m in zip(members, numbers) if m == n]
            stress = max((phones[k][3] for k in ks if features(phones[k][2]).is_vowel), default=0)
            timed_syllables.append(TimedSyllable(phones[ks[0]][0] / rate, phones[ks[-1]][1] / rate, w, stress))
        for k, m in zip(members, numbers):
            syllable_of[k] = base + m
    timed_phones = [TimedPhone(phone, start / rate, end / rate,
                               renumber.get(word) if word is not None else None, syllable_of.get(k))
                    for k, (start, end, phone, _, word) in enumerate(phones)]
    return Timeline(phones=timed_phones, words=timed_words, syllables=timed_syllables)
