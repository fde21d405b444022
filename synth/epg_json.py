"""The EPG JSON file (``intraoral epg -o F.json``) written chunk by chunk, its numbers formatted by NumPy.

The text is exactly ``json.dumps(epg_frames_to_json(...), ensure_ascii=False) + "\\n"`` (see
:func:`synth.epg.epg_frames_to_json` for the fields): every frame of a chunk is laid out in one row
of a byte matrix (fixed-width slots, unused bytes zero) and the zeros are dropped, so a minute of
frames costs a few array operations instead of a dictionary and a float ``repr`` per value. A
number is printed as Python prints the rounded float (``0.25``, ``-0.0``, ``12.0``), NaN as
``null``. Values too large for that layout (never met in practice) go through :mod:`json`.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from decimal import Decimal
from typing import Iterable

import numpy as np

from synth.types import EpgFrames

_LARGEST = 1e12
"""Above this a value is written by :mod:`json` (its digits would not fit the slots)."""


@dataclass
class EpgChunk:
    """Consecutive EPG frames with what the JSON form gives beside them: ``activations``
    [shape=(k, P)] as the model applied them, named by ``parameters``, and ``lip_gap_mm`` and
    ``port_area_cm2`` [shape=(k,)] (``None`` for a model without lips and velum)."""

    epg: EpgFrames
    activations: np.ndarray | None = None
    parameters: tuple[str, ...] = ()
    lip_gap_mm: np.ndarray | None = None
    port_area_cm2: np.ndarray | None = None


def write_epg_json(path: str | os.PathLike, chunks: Iterable[EpgChunk], model=None, timeline=None) -> int:
    """Write the EPG JSON of ``chunks`` to ``path`` atomically; returns the number of frames."""
    from synth.atomic import atomic_output

    rows = getattr(model, "electrode_rows", None)
    columns = getattr(model, "electrode_columns", None)
    frames = 0
    with atomic_output(path) as tmp, open(tmp, "wb") as out:
        from synth.epg import N_ELECTRODES

        out.write(f'{{"electrodes": {N_ELECTRODES}, "frames": ['.encode())
        for chunk in chunks:
            if chunk.epg.contacts.shape[0] == 0:
                continue
            if frames:
                out.write(b", ")
            out.write(frames_json(chunk, rows, columns))
            frames += chunk.epg.contacts.shape[0]
        out.write(b"]")
        if timeline is not None:
            from synth.epg import phone_intervals

            out.write(b', "phones": ' + json.dumps(phone_intervals(timeline), ensure_ascii=False).encode("utf-8"))
        out.write(b"}\n")
    return frames


def frames_json(chunk: EpgChunk, rows=None, columns=None) -> bytes:
    """The chunk's frames as JSON objects joined by ``", "`` (UTF-8), as :mod:`json` writes them."""
    from synth.epg import pattern_grid

    epg = chunk.epg
    n = epg.contacts.shape[0]
    numbers = {"time": _python_rounded(epg.times_s, 4), "cog": _python_rounded(epg.cog, 4),
               "lat": _python_rounded(epg.lat, 4)}
    names = list(chunk.parameters) if chunk.activations is not None else []
    activations = np.asarray(chunk.activations, float) if names else None
    parameters = [_numpy_rounded(activations[:, j], 4) for j in range(len(names))]
    tract = []
    if chunk.lip_gap_mm is not None:
        tract = [("lip_gap_mm", _numpy_rounded(chunk.lip_gap_mm, 3)),
                 ("port_area_cm2", _numpy_rounded(chunk.port_area_cm2, 4))]
    in_order = [numbers["time"], numbers["cog"], numbers["lat"], *parameters, *(v for _, v in tract)]
    if any(v is None for v in in_order):
        return _json_fallback(chunk, rows, columns)
    time_slot, cog_slot, lat_slot, *rest = _number_slots(in_order)
    # (literal text before the slot, the slot's bytes) in the order json.dumps writes a frame
    slots = [('{"time": ', time_slot), (', "pattern": ', _pattern_bytes(pattern_grid(epg.contacts, rows, columns))),
             (', "cog": ', cog_slot), (', "lat": ', lat_slot)]
    for j, name in enumerate(names):
        slots.append(((', "parameters": {' if j == 0 else ", ") + _key(name), rest[j]))
    closing = "}" if names else ""
    for (name, _), slot in zip(tract, rest[len(names):]):
        slots.append((closing + ", " + _key(name), slot))
        closing = ""
    pieces = []
    for text, slot in slots:
        pieces += [_literal(text, n), slot]
    pieces.append(_literal(closing + "}, ", n))
    table = np.concatenate(pieces, axis=1)
    return table[table != 0].tobytes()[:-2]


def _key(name: str) -> str:
    return json.dumps(name, ensure_ascii=False) + ": "


def _literal(text: str, n: int) -> np.ndarray:
    row = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    return np.broadcast_to(row, (n, row.size))


def _pattern_bytes(grid: np.ndarray) -> np.ndarray:
    """``["........", ...]`` (the eight rows of :func:`synth.epg.pattern_grid` [shape=(n, 64)] as
    strings) per frame [shape=(n, 98)] uint8."""
    n = grid.shape[0]
    out = np.zeros((n, 8, 12), dtype=np.uint8)   # '"', eight characters, '"', ', ' per row
    out[:, :, 0] = out[:, :, 9] = ord('"')
    out[:, :, 1:9] = grid.reshape(n, 8, 8)
    out[:, :7, 10], out[:, :7, 11] = ord(","), ord(" ")
    edge = np.zeros((n, 1), np.uint8)
    return np.concatenate([edge + ord("["), out.reshape(n, 96), edge + ord("]")], axis=1)


def _python_rounded(values, decimals: int):
    """``(scaled, negative, missing, decimals)`` for :func:`_number_bytes` of ``round(v, decimals)``
    (Python's correctly rounded ``round``), NaN missing; ``None`` when a value is too large."""
    v = np.asarray(values, dtype=float)
    missing = np.isnan(v)
    v = np.where(missing, 0.0, v)
    if not np.all(np.abs(v) <= _LARGEST):
        return None
    scaled = v * 10.0 ** decimals
    k = np.rint(scaled)
    # Near a tie the product's own rounding can send rint the other way than the exact value
    # would: those few values are rounded by Python.
    for i in np.nonzero(np.abs(np.abs(scaled - np.floor(scaled)) - 0.5) < 1e-6)[0]:
        exact = round(float(v[i]), decimals)
        k[i] = np.copysign(float(Decimal(repr(exact)).scaleb(decimals)), exact)
    return k, np.signbit(k) & ~missing, missing, decimals


def _numpy_rounded(values, decimals: int):
    """The same for ``numpy.round(values, decimals)`` (multiply, round half to even, divide, as
    :func:`synth.epg.frame_dicts` rounds them); ``None`` for a value not finite or too large."""
    v = np.asarray(values, dtype=float)
    if not np.all(np.abs(v) <= _LARGEST):
        return None
    k = np.rint(v * 10.0 ** decimals)
    return k, np.signbit(k), np.zeros(v.shape, bool), decimals


def _number_slots(numbers: list) -> list[np.ndarray]:
    """:func:`_number_bytes` of each of ``numbers`` (``(scaled, negative, missing, decimals)``, one
    value per frame), those with the same decimals made in one go; each [shape=(n, width)]."""
    slots: list = [None] * len(numbers)
    for decimals in sorted({number[3] for number in numbers}):
        group = [k for k, number in enumerate(numbers) if number[3] == decimals]
        stacked = [np.stack([numbers[k][part] for k in group], axis=1) for part in range(3)]
        table = _number_bytes(*stacked, decimals)
        for j, k in enumerate(group):
            slots[k] = table[:, j]
    return slots


def _number_bytes(scaled: np.ndarray, negative: np.ndarray, missing: np.ndarray, decimals: int) -> np.ndarray:
    """Shortest ``repr`` of ``scaled / 10**decimals`` per value [shape=(..., width)] uint8, zeros where
    a digit is left out: sign, integer digits without leading zeros, ``.``, decimals without
    trailing zeros (at least one); ``null`` where ``missing``."""
    magnitude = np.abs(scaled).astype(np.int64)
    whole, fraction = np.divmod(magnitude, 10 ** decimals)
    int_digits = max(1, len(str(int(whole.max())))) if whole.size else 1
    out = np.zeros(scaled.shape + (1 + int_digits + 1 + decimals,), dtype=np.uint8)
    out[..., 0] = np.where(negative, ord("-"), 0)
    zero = np.uint8(ord("0"))
    for j in range(int_digits):
        power = 10 ** (int_digits - 1 - j)
        digit = ((whole // power) % 10).astype(np.uint8)
        shown = (whole >= power) | (j == int_digits - 1)
        out[..., 1 + j] = np.where(shown, digit + zero, 0)
    out[..., 1 + int_digits] = ord(".")
    for j in range(decimals):
        power = 10 ** (decimals - 1 - j)
        digit = ((fraction // power) % 10).astype(np.uint8)
        shown = (fraction % (10 * power) != 0) | (j == 0)  # trailing zeros are left out
        out[..., 2 + int_digits + j] = np.where(shown, digit + zero, 0)
    if missing.any():
        out[missing] = 0
        out[missing, :4] = np.frombuffer(b"null", np.uint8)
    return out


def _json_fallback(chunk: EpgChunk, rows, columns) -> bytes:
    """The chunk's frames through :mod:`json` (for values the byte layout does not cover)."""
    from types import SimpleNamespace

    from synth.epg import frame_dicts

    frames = frame_dicts(chunk.epg, SimpleNamespace(electrode_rows=rows, electrode_columns=columns),
                         chunk.activations, list(chunk.parameters), chunk.lip_gap_mm, chunk.port_area_cm2)
    return json.dumps(frames, ensure_ascii=False)[1:-1].encode("utf-8")
