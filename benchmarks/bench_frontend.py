"""Front-end throughput over 1000 Swedish sentences (prints sentences/s; target >= 1000/s).

Three measurements:
  batch      the 1000 sentences as one text, one analyse() call, espeak-ng cache cold
             (every unknown word goes to espeak-ng in one batched call);
  per call   1000 analyse() calls, one sentence each, cache cold at the start;
  warm       the same 1000 calls again with every word already cached.
For comparison it also times espeak-ng alone phonemising the same sentences in one batch.

Run from the repository root:  python benchmarks/bench_frontend.py
"""

from __future__ import annotations

import random
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synth import espeak_phonemes  # noqa: E402
from synth.frontend import analyse, _espeak_analyses  # noqa: E402

SUBJECTS = ["Flickan", "Pojken", "Min syster", "Läraren", "Hon", "Olov", "Barnen", "Mannen", "Kvinnan", "Vi"]
VERBS = ["ser", "köper", "läser", "hittar", "tycker om", "skriver", "ritar", "målar", "tappar", "glömmer"]
OBJECTS = ["en bok", "stora båtar", "tjugo kjolar", "kalla vinterkvällar", "sjösjuka sjömän", "ett brev",
           "fina stjärnor", "gamla cyklar", "kortare skjortor", "den röda bilen"]
PLACES = ["i kyrkan", "på stationen", "vid sjön", "i Stockholm", "under bordet", "efter skolan",
          "klockan 14:30", "år 1987", "hemma", "i skogen"]


def sentences(n: int, seed: int = 2003) -> list[str]:
    rng = random.Random(seed)
    out = []
    for i in range(n):
        extra = f" nummer {rng.randint(1, 999)}" if i % 7 == 0 else ""
        out.append(f"{rng.choice(SUBJECTS)} {rng.choice(VERBS)} {rng.choice(OBJECTS)} "
                   f"{rng.choice(PLACES)}{extra}, sa {rng.choice(SUBJECTS).lower()}.")
    return out


def cold() -> None:
    espeak_phonemes.clear_cache()
    _espeak_analyses.clear()


def main() -> None:
    texts = sentences(1000)
    analyse(" ".join(sentences(200, seed=1)))  # load lexicon and rules, start espeak-ng, fill lru caches
    n = len(texts)

    cold()
    t0 = time.perf_counter()
    u = analyse(" ".join(texts))
    batch_s = time.perf_counter() - t0

    cold()
    t0 = time.perf_counter()
    for t in texts:
        analyse(t)
    per_call_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    for t in texts:
        analyse(t)
    warm_s = time.perf_counter() - t0

    from phonemizer.separator import Separator
    backend = espeak_phonemes.backend()
    t0 = time.perf_counter()
    backend.phonemize(texts, separator=Separator(phone=" ", word="|"), strip=True)
    espeak_s = time.perf_counter() - t0

    print(f"front end, {n} sentences ({len(u.words)} words):")
    print(f"  batch (one text, cold cache):   {n / batch_s:8.0f} sentences/s  ({batch_s * 1000:.0f} ms)")
    print(f"  per call (cold cache at start): {n / per_call_s:8.0f} sentences/s  ({per_call_s * 1000:.0f} ms)")
    print(f"  per call (warm cache):          {n / warm_s:8.0f} sentences/s  ({warm_s * 1000:.0f} ms)")
    print(f"  espeak-ng alone, one batch:     {n / espeak_s:8.0f} sentences/s  ({espeak_s * 1000:.0f} ms)")
    print(f"  ratio batch / espeak-ng alone:  {espeak_s / batch_s:8.2f}")
    print(f"  target >= 1000 sentences/s:     {'met' if n / batch_s >= 1000 else 'NOT met'} (batch)")


if __name__ == "__main__":
    main()
