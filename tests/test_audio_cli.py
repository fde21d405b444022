"""``intraoral audio``: text or a timing file -> WAV/FLAC, driven through the CLI as a user would."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import run_cli
from synth.audio import read_audio
from synth.types import TimedPhone, TimedWord, TimedSyllable, Timeline

TEXT = "Sju sjösjuka sjömän"


def _timeline_json(path) -> Timeline:
    timeline = Timeline(
        phones=[TimedPhone("_", 0.0, 0.1), TimedPhone("m", 0.1, 0.18, 0, 0), TimedPhone("ɑː", 0.18, 0.4, 0, 0),
                TimedPhone("l", 0.4, 0.47, 0, 1), TimedPhone("a", 0.47, 0.58, 0, 1),
                TimedPhone("n", 0.58, 0.7, 0, 1), TimedPhone("_", 0.7, 0.8)],
        words=[TimedWord("målan", 0.1, 0.7, 2)],
        syllables=[TimedSyllable(0.1, 0.4, 0, 1), TimedSyllable(0.4, 0.7, 0, 0)],
    )
    path.write_text(json.dumps(timeline.to_dict(), ensure_ascii=False), encoding="utf-8")
    return timeline


def test_audio_from_text_writes_a_wav_as_long_as_the_timeline(tmp_path):
    from synth.frontend import analyse
    from synth.timing import build_timeline

    out = tmp_path / "sju.wav"
    result = run_cli("audio", TEXT, "-o", str(out))
    assert result.returncode == 0, result.stderr
    samples, rate = read_audio(out)
    timeline = build_timeline(analyse(TEXT))
    assert rate == 22050
    assert len(samples) == round(timeline.duration_s * rate)
    assert 0.3 < np.max(np.abs(samples)) <= 1.0  # speech, not silence
    assert [p.name for p in tmp_path.iterdir()] == ["sju.wav"]


def test_audio_follows_the_timeline_command_for_the_same_text_and_rate(tmp_path):
    timeline = run_cli("timeline", TEXT, "--rate", "1.5", "--format", "json")
    assert timeline.returncode == 0, timeline.stderr
    duration_s = max(p["end"] for p in json.loads(timeline.stdout)["phones"])
    out = tmp_path / "fast.flac"
    result = run_cli("audio", TEXT, "--rate", "1.5", "--sample-rate", "16000", "-o", str(out), "--quiet")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    samples, rate = read_audio(out)
    assert rate == 16000
    assert len(samples) == round(duration_s * 16000)
    slow = run_cli("timeline", TEXT, "--format", "json")
    assert duration_s < max(p["end"] for p in json.loads(slow.stdout)["phones"])


def test_audio_from_a_timing_file_is_deterministic(tmp_path):
    timing = tmp_path / "malan.json"
    timeline = _timeline_json(timing)
    first, second = tmp_path / "a.wav", tmp_path / "b.wav"
    for out in (first, second):
        result = run_cli("audio", "--timing", str(timing), "-o", str(out))
        assert result.returncode == 0, result.stderr
    samples, rate = read_audio(first)
    assert len(samples) == round(timeline.duration_s * rate)
    assert first.read_bytes() == second.read_bytes()


@pytest.mark.parametrize("suffix", [".TextGrid", ".pho"])
def test_audio_from_a_textgrid_or_pho_lasts_as_long_as_its_timing(tmp_path, suffix):
    from synth.formats import read_timeline, write_timeline

    timeline = _timeline_json(tmp_path / "malan.json")
    timing = tmp_path / f"malan{suffix}"
    write_timeline(timeline, timing)
    out = tmp_path / "out.wav"
    result = run_cli("audio", "--timing", str(timing), "-o", str(out))
    assert result.returncode == 0, result.stderr
    samples, rate = read_audio(out)
    assert len(samples) == round(read_timeline(timing).duration_s * rate)
    assert np.max(np.abs(samples)) > 0.3


def test_espeak_voice_writes_its_own_audio(tmp_path):
    out, resampled = tmp_path / "espeak.wav", tmp_path / "espeak16k.flac"
    result = run_cli("audio", TEXT, "--voice", "espeak", "-o", str(out))
    assert result.returncode == 0, result.stderr
    samples, rate = read_audio(out)
    assert len(samples) / rate > 0.5 and np.max(np.abs(samples)) > 0.05
    result = run_cli("audio", TEXT, "--voice", "espeak", "--sample-rate", "16000", "-o", str(resampled))
    assert result.returncode == 0, result.stderr
    samples_16k, rate_16k = read_audio(resampled)
    assert rate_16k == 16000 and abs(len(samples_16k) / 16000 - len(samples) / rate) < 0.002


@pytest.mark.parametrize("args, message", [
    (["hej", "-o", "{tmp}/out.mp3"], "must end in .wav or .flac"),
    (["hej", "-o", "{tmp}/missing/out.wav"], "does not exist"),
    (["hej", "--rate", "0", "-o", "{tmp}/out.wav"], "rate 0.0: expected a speaking rate between 0.2 and 5"),
    (["hej", "--sample-rate", "100", "-o", "{tmp}/out.wav"], "--sample-rate 100"),
    (["--timing", "{tmp}/nope.json", "-o", "{tmp}/out.wav"], "nope.json"),
    (["--timing", "{tmp}/bad.json", "-o", "{tmp}/out.wav"], "bad.json"),
    (["hej", "--timing", "{tmp}/bad.json", "-o", "{tmp}/out.wav"], "not both"),
    (["-o", "{tmp}/out.wav"], "no input"),
], ids=["bad-suffix", "missing-folder", "zero-rate", "bad-sample-rate", "missing-timing", "malformed-timing",
        "text-and-timing", "no-text"])
def test_bad_input_gives_one_line_exit_2_and_no_file(tmp_path, args, message):
    (tmp_path / "bad.json").write_text('{"phones": [{"phone": "a", "start": 0.0}', encoding="utf-8")
    result = run_cli("audio", *[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.json"]


def _shipped_and_custom_audio(tmp_path, text, formants_rules, *options):
    """(path, path): `intraoral audio TEXT OPTIONS` with the shipped rules, then with a rules folder
    whose formants.rules is ``formants_rules`` (the other rule files shipped)."""
    custom = tmp_path / "custom"
    custom.mkdir()
    (custom / "formants.rules").write_text(formants_rules, encoding="utf-8")
    shipped_wav, custom_wav = tmp_path / "shipped.wav", tmp_path / "custom.wav"
    assert run_cli("audio", text, *options, "-o", str(shipped_wav)).returncode == 0
    result = run_cli("audio", text, *options, "--rules", str(custom), "-o", str(custom_wav))
    assert result.returncode == 0, result.stderr
    return shipped_wav, custom_wav


def test_rules_folder_replaces_the_formant_rules(tmp_path):
    from rules import read_rule_text

    shipped = read_rule_text("formants.rules")
    assert "\nɑː   600  900 " in shipped
    default, changed = _shipped_and_custom_audio(tmp_path, "mat", shipped.replace("\nɑː   600  900 ", "\nɑː   600 1400 "),
                                                 "--voice", "formant")
    assert default.read_bytes() != changed.read_bytes()


def _band_db(samples, rate, start_s, end_s, lo_hz, hi_hz) -> float:
    """Mean power spectral density (dB) of ``samples`` between ``start_s`` and ``end_s`` over
    ``lo_hz`` .. ``hi_hz``."""
    from scipy.signal import welch

    freqs, power = welch(samples[int(start_s * rate):int(end_s * rate)], rate, nperseg=256)
    return float(10 * np.log10(power[(freqs >= lo_hz) & (freqs < hi_hz)].mean()))


def test_f_from_the_cli_has_its_noise_above_1_khz_and_a_flat_bypass_brings_it_back(tmp_path):
    """/f/'s frication goes through the high-passed bypass (ABH of formants.rules): in `intraoral
    audio afa` the middle of /f/ is at least 10 dB weaker at 250-800 Hz than at 2.5-8 kHz. A rules
    folder that gives /f/ the flat bypass (AB) instead makes it as loud below 800 Hz as above, with
    the same level above 2.5 kHz; and a formants.rules without BHP still loads."""
    from rules import read_rule_text
    from synth.frontend import analyse
    from synth.timing import build_timeline

    shipped = read_rule_text("formants.rules")
    line = next(l for l in shipped.splitlines() if l.startswith("f "))
    assert "ABH=0" in line
    text = shipped.replace(line, line.replace("ABH=0", "AB=0")).replace(" BHP=1500", "")
    shaped_wav, flat_wav = _shipped_and_custom_audio(tmp_path, "afa", text)
    phone = next(p for p in build_timeline(analyse("afa")).phones if p.phone.rstrip("ː") == "f")
    quarter = 0.25 * (phone.end - phone.start)
    middle = (phone.start + quarter, phone.end - quarter)
    levels = {}
    for name, path in (("shaped", shaped_wav), ("flat", flat_wav)):
        samples, rate = read_audio(path)
        levels[name] = (_band_db(samples, rate, *middle, 250, 800), _band_db(samples, rate, *middle, 2500, 8000))
    (shaped_low, shaped_high), (flat_low, flat_high) = levels["shaped"], levels["flat"]
    assert shaped_high - shaped_low >= 10.0, levels
    assert abs(flat_high - flat_low) < 5.0, levels
    assert abs(shaped_high - flat_high) < 3.0, levels


def test_syntax_error_in_a_rules_folder_names_file_line_and_column(tmp_path):
    from rules import read_rule_text

    broken = tmp_path / "broken"
    broken.mkdir()
    lines = read_rule_text("formants.rules").splitlines()
    number = next(i for i, line in enumerate(lines, start=1) if line.startswith("s "))
    lines[number - 1] = lines[number - 1].replace("AF=58", "AF=loud")
    (broken / "formants.rules").write_text("\n".join(lines) + "\n", encoding="utf-8")
    out = tmp_path / "out.wav"
    result = run_cli("audio", "hej", "--rules", str(broken), "-o", str(out))
    assert result.returncode == 2
    column = lines[number - 1].index("AF=loud") + 1
    assert f"formants.rules:{number}:{column}: expected a number for AF" in result.stderr
    assert not out.exists()


def test_text_from_stdin_and_from_a_file_give_the_same_audio(tmp_path):
    (tmp_path / "text.txt").write_text("Hej på dig", encoding="utf-8")
    outs = [tmp_path / "arg.wav", tmp_path / "stdin.wav", tmp_path / "file.wav"]
    assert run_cli("audio", "Hej på dig", "-o", str(outs[0])).returncode == 0
    assert run_cli("audio", "-", "-o", str(outs[1]), input="Hej på dig").returncode == 0
    assert run_cli("audio", "--text-file", str(tmp_path / "text.txt"), "-o", str(outs[2])).returncode == 0
    assert outs[0].read_bytes() == outs[1].read_bytes() == outs[2].read_bytes()


def test_the_formant_voice_gives_r_the_low_f3_of_swedish_r(tmp_path):
    """formants.rules puts /r/'s F3 at 1.8 kHz (an apical /r/'s, below the vowels' 2.3-2.6 kHz): in
    `intraoral audio ara --voice formant` the LPC F3 in the middle of /r/ is under 2.1 kHz while the
    vowels' stays above 2.3 kHz."""
    from synth.frontend import analyse
    from synth.timing import build_timeline
    from test_audio import formants_by_lpc

    out = tmp_path / "ara.wav"
    result = run_cli("audio", "ara", "--voice", "formant", "-o", str(out))
    assert result.returncode == 0, result.stderr
    samples, rate = read_audio(out)
    phones = build_timeline(analyse("ara")).phones
    r = next(p for p in phones if p.phone.rstrip("ː") == "r")
    vowel = next(p for p in phones if p.phone == "ɑː")
    quarter = 0.25 * (r.end - r.start)
    r_f3 = formants_by_lpc(samples, rate, r.start + quarter - 0.01, r.end - quarter + 0.01)[2]
    vowel_f3 = formants_by_lpc(samples, rate, vowel.start + 0.3 * (vowel.end - vowel.start),
                               vowel.end - 0.3 * (vowel.end - vowel.start))[2]
    assert r_f3 < 2100.0 < 2300.0 < vowel_f3, (r_f3, vowel_f3)


def test_v_from_the_cli_is_a_weak_approximant(tmp_path):
    """/v/ is voiced weakly (AV 42 of formants.rules; at 50 it was only 22 dB under the vowel in
    `ava`, and the recogniser heard /v/ better quieter: +0.05 nats per token): the middle half of
    /v/ in `intraoral audio ava` is at least 26 dB under the middle half of the vowel before it."""
    from synth.frontend import analyse
    from synth.timing import build_timeline

    out = tmp_path / "ava.wav"
    result = run_cli("audio", "ava", "-o", str(out))
    assert result.returncode == 0, result.stderr
    samples, rate = read_audio(out)
    phones = build_timeline(analyse("ava")).phones
    v = next(p for p in phones if p.phone.rstrip("ː") == "v")
    vowel = phones[phones.index(v) - 1]

    def rms(p):
        quarter = 0.25 * (p.end - p.start)
        part = samples[int((p.start + quarter) * rate):int((p.end - quarter) * rate)].astype(float)
        return np.sqrt(np.mean(part ** 2))

    level = 20 * np.log10(rms(v) / rms(vowel))
    assert level <= -26.0, level


def _cli_audio_and_phones(tmp_path, word):
    """(samples, rate, timed phones) of ``intraoral audio WORD``."""
    from synth.frontend import analyse
    from synth.timing import build_timeline

    out = tmp_path / f"{word}.wav"
    result = run_cli("audio", word, "-o", str(out))
    assert result.returncode == 0, result.stderr
    samples, rate = read_audio(out)
    return samples.astype(float), rate, build_timeline(analyse(word)).phones


def _consonant_and_vowel_before(phones, symbol):
    consonant = next(p for p in phones if p.phone.rstrip("ː") == symbol)
    return consonant, phones[phones.index(consonant) - 1]


def _middle_power(samples, rate, phone):
    quarter = 0.25 * (phone.end - phone.start)
    part = samples[int((phone.start + quarter) * rate):int((phone.end - quarter) * rate)]
    return float(np.mean(part ** 2))


def _burst_db(tmp_path, word, symbol):
    """Loudest 5 ms of the stop ``symbol`` in ``intraoral audio WORD`` (its burst), dB against the
    middle half of the vowel before it."""
    samples, rate, phones = _cli_audio_and_phones(tmp_path, word)
    stop, vowel = _consonant_and_vowel_before(phones, symbol)
    window = int(0.005 * rate)
    power = np.convolve(samples[int(stop.start * rate):int(stop.end * rate)] ** 2, np.ones(window) / window, "valid")
    return 10 * np.log10(power.max() / _middle_power(samples, rate, vowel))


def test_voiceless_bursts_from_the_cli_are_weakest_at_the_lips_and_strongest_at_the_velum(tmp_path):
    """Burst strength follows the cavity in front of the release (Stevens 1998, ch. 7): /p/ has none
    and the weakest burst, /k/'s long front cavity the strongest. With the earlier rules /k/ (burst
    56) was 6 dB under /t/ and the recogniser heard it worse; now (64) it is not under /t/ by more
    than 2 dB, and /p/ (46) stays at least 6 dB under /t/, in `apa ata aka`."""
    p, t, k = (_burst_db(tmp_path, "a" + c + "a", c) for c in "ptk")
    assert p <= t - 6.0, (p, t, k)
    assert k >= t - 2.0, (p, t, k)


def test_b_from_the_cli_has_a_near_silent_closure(tmp_path):
    """/b/ is voiced weakly during its closure (AV 28 of formants.rules): at AV 40 the middle of the
    closure in `aba` was 30 dB under the vowel, louder than /d/'s, and the recogniser heard /b/
    better weaker (+0.044 nats per token); now it is at least 36 dB under the vowel."""
    samples, rate, phones = _cli_audio_and_phones(tmp_path, "aba")
    b, vowel = _consonant_and_vowel_before(phones, "b")
    level = 10 * np.log10(_middle_power(samples, rate, b) / _middle_power(samples, rate, vowel))
    assert level <= -36.0, level


def test_n_from_the_cli_has_a_murmur_near_the_vowels_level(tmp_path):
    """The nasal murmur of /n/ (AV 58) is at most 14 dB under the vowel before it in `ana` (15 dB at
    AV 56; espeak's /n/ is 9 dB under its vowels)."""
    samples, rate, phones = _cli_audio_and_phones(tmp_path, "ana")
    n, vowel = _consonant_and_vowel_before(phones, "n")
    level = 10 * np.log10(_middle_power(samples, rate, n) / _middle_power(samples, rate, vowel))
    assert level >= -14.0, level


def test_an_l_after_an_aspirated_stop_starts_voiceless_from_the_cli_an_r_does_not(tmp_path):
    """The aspiration of /k/ runs on into the /l/ of `intraoral audio kla` (devoiced_sonorant_ms of
    formants.rules): /l/'s first 15 ms have at least 25 dB less voicing (below 400 Hz) than its
    middle, with noise at 2-5 kHz no more than 35 dB under that middle; with a rules folder without
    the key the voicing starts with the /l/ (its first 15 ms within 15 dB of its middle, the
    voicing's onset ramp and the formant transition), as it does with the /r/ of `kra`."""
    from rules import read_rule_text
    from synth.frontend import analyse
    from synth.timing import build_timeline

    shipped = read_rule_text("formants.rules")
    assert "devoiced_sonorant_ms=20" in shipped
    # a file written before the key existed: it loads, and means no devoicing
    devoiced_wav, voiced_wav = _shipped_and_custom_audio(tmp_path, "kla",
                                                         shipped.replace("set devoiced_sonorant_ms=20\n", ""))
    phones = build_timeline(analyse("kla")).phones
    lateral = next(p for p in phones if p.phone.rstrip("ː") == "l")
    start = (lateral.start, lateral.start + 0.015)
    middle = (lateral.start + 0.25 * (lateral.end - lateral.start), lateral.end - 0.25 * (lateral.end - lateral.start))
    samples, rate = read_audio(devoiced_wav)
    assert _band_db(samples, rate, *middle, 50, 400) - _band_db(samples, rate, *start, 50, 400) >= 25.0
    assert _band_db(samples, rate, *start, 2000, 5000) > _band_db(samples, rate, *middle, 50, 400) - 35.0
    samples, rate = read_audio(voiced_wav)
    assert _band_db(samples, rate, *middle, 50, 400) - _band_db(samples, rate, *start, 50, 400) < 15.0
    # /r/ is not devoiced: aspiration through its alveolar constriction was heard as a /t/ release
    samples, rate, phones = _cli_audio_and_phones(tmp_path, "kra")
    trill = next(p for p in phones if p.phone.rstrip("ː") == "r")
    start = (trill.start, trill.start + 0.015)
    middle = (trill.start + 0.25 * (trill.end - trill.start), trill.end - 0.25 * (trill.end - trill.start))
    assert _band_db(samples, rate, *middle, 50, 400) - _band_db(samples, rate, *start, 50, 400) < 15.0
