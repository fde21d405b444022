"""The ``RuleSet``: every rule file of the project, read once from one folder, checked, immutable.

A stage never finds its rules by itself: it is handed a RuleSet (``analyse(text, rules=...)``,
``build_timeline(utterance, rules=...)``, ``build_trajectories(timeline, rules=...)``,
``formant_voice(timeline, rules=...)``). ``rules=None`` everywhere means the shipped rules
(:func:`default_rules`). A folder given to :meth:`RuleSet.load` replaces each shipped file it holds
(the CLI's ``--rules DIR``); the files it lacks stay the shipped ones. Every file is parsed when the
RuleSet is made, so a mistake in any of them is reported at once as ``file:line:column: ...``.

Nothing here reads or writes the environment. The EPG tuner varies targets in memory with
:meth:`RuleSet.with_targets`, which returns a new RuleSet and leaves this one untouched.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

from synth.errors import IntraoralError

FRONT_END_FILES = ("onsets.txt", "repair.txt", "stress.txt", "accent.txt", "inflection.txt", "abbreviations.txt")
"""Rule files of the front end (text -> syllabified phones)."""
STAGE_FILES = ("articulators.txt", "durations.rules", "targets.rules", "lags.rules", "formants.rules")
"""Rule files of timing, trajectories and the formant voice."""
LABEL_FILES = ("ipa.txt", "notation-arpabet.tsv", "notation-xsampa.tsv", "phonemap-mfa-swedish.tsv")
"""Tables that turn the phone labels of other phone sets in timing files into Swedish phones."""
REFERENCE_FILES = ("contacts.rules", "vowel_formants.tsv")
"""What the checks and tuners measure against: contact classes (EPG) and vowel formants."""
FIXED_FILES = ("phones.txt", "symbols.tsv")
"""The phone set and the symbol map: shared by every stage, model and file format, so a rules
folder cannot replace them (a copy there is refused with a clear message)."""
RULE_FILES = FIXED_FILES + FRONT_END_FILES + STAGE_FILES + LABEL_FILES + REFERENCE_FILES
"""Every rule file the project reads."""


def shipped_folder() -> Path:
    """The folder of the shipped rule files."""
    from rules import rule_file

    return rule_file("phones.txt").parent


@dataclass(frozen=True, eq=False)
class RuleSet:
    """All rules of one synthesis. Build with :meth:`load` (or :func:`default_rules`), never by hand.

    ``paths`` maps each rule file name to the file it was read from. The front-end rules are
    read-only mappings; ``durations``, ``targets``, ``lags`` and ``formants`` are the parsed rule
    files of :mod:`rules.loader` and :mod:`synth.formant`.
    """

    folder: Path | None
    """The ``--rules`` folder, or ``None`` for the shipped rules alone."""
    paths: Mapping[str, Path]
    onsets: frozenset
    """Legal syllable onsets (``onsets.txt``) as phone tuples."""
    repairs: Mapping[str, Mapping[tuple, tuple]]
    """Sections of ``repair.txt``: ``{section: {left phones: right phones}}``."""
    repair_order: tuple[str, ...]
    """The steps of ``repair.txt``'s ``[order]`` section: the order the repairs apply in."""
    stress_endings: Mapping[str, tuple[str, ...]]
    accent: tuple
    """Rules of ``accent.txt`` (:class:`synth.syllabify.AccentRule`) in order."""
    inflections: tuple
    """Endings of ``inflection.txt`` (:class:`synth.syllabify.Inflection`), longest first."""
    abbreviations: Mapping[str, tuple[str, ...]]
    durations: object
    targets: object
    lags: object
    formants: object
    articulators: object = None
    """The articulator table (``articulators.txt``, :class:`rules.articulators.ArticulatorTable`):
    the parameters ``targets.rules`` and ``lags.rules`` may name, the columns of trajectories."""
    phone_labels: object = None
    """The label tables (``ipa.txt``, ``notation-*.tsv``, ``phonemap-mfa-swedish.tsv``:
    :class:`synth.phonemap.LabelTables`) that read other phone sets' labels in timing files."""
    contacts: object = None
    """The contact classes of ``contacts.rules`` (:class:`synth.contacts.ContactRules`)."""
    vowel_formants: Mapping = None
    """``vowel_formants.tsv``: ``{vowel: synth.vowel_fit.VowelTarget}`` (F1-F3 Hz, source)."""

    @classmethod
    def load(cls, folder: str | os.PathLike | None = None) -> "RuleSet":
        """Read and check every rule file: from ``folder`` where it has one, else the shipped one.

        Raises :class:`IntraoralError` for a missing folder, a copy of ``phones.txt`` or
        ``symbols.tsv`` in it, or any mistake in a rule file (``file:line:column: ...``).
        """
        paths = _paths(folder)
        return _parse_all(None if folder is None else Path(folder), paths)

    def read_again(self) -> "RuleSet":
        """The rules of the same folder (or the shipped ones) read from disk again, e.g. after a
        tuner's ``--write`` changed a file this RuleSet was read from."""
        if self.folder is None:
            forget_default_rules()
            return default_rules()
        return RuleSet.load(self.folder)

    def with_targets(self, changes: Mapping[str, Mapping[str, tuple[float, float | None]]]) -> "RuleSet":
        """A new RuleSet whose plain ``phone X`` target blocks give the values of ``changes``.

        ``changes`` is ``{phone: {parameter: (onset, offset_or_None)}}`` (as
        :func:`rules.loader.target_table` returns); a phone that shares a block (``phone p,b,m``)
        gets its own block after it. Values are checked like the file's; this RuleSet is unchanged.
        """
        from rules.loader import targets_with_changes

        return replace(self, targets=targets_with_changes(self.targets, changes))

    def describe(self) -> list[tuple[Path, str]]:
        """``(path, summary)`` of every rule file, for ``intraoral rules``."""
        d, t, lg, f = self.durations, self.targets, self.lags, self.formants
        summary = {
            "phones.txt": lambda: f"{len(_phone_table())} phones",
            "symbols.tsv": lambda: f"{len(_symbol_map().sampa)} phones mapped",
            "onsets.txt": lambda: f"{len(self.onsets)} onsets",
            "repair.txt": lambda: f"{len(self.repairs)} sections, {sum(map(len, self.repairs.values()))} repairs, "
                                  f"{len(self.repair_order)} steps in order",
            "stress.txt": lambda: f"{sum(map(len, self.stress_endings.values()))} endings",
            "accent.txt": lambda: f"{len(self.accent)} accent rules",
            "inflection.txt": lambda: f"{len(self.inflections)} endings",
            "abbreviations.txt": lambda: f"{len(self.abbreviations)} abbreviations",
            "durations.rules": lambda: f"{len(d.inherent)} inherent, {len(d.factors)} factor rules, "
                                       f"{len(d.pauses_ms)} pauses",
            "targets.rules": lambda: f"{len(t.blocks)} phone blocks, "
                                     f"{sum(len(b.targets) for b in t.blocks)} parameter targets",
            "lags.rules": lambda: f"{len(lg.lags)} lag, {len(lg.reaches)} reach rules",
            "formants.rules": lambda: f"{len(f.phones)} phones, {len(f.settings)} settings",
            "articulators.txt": lambda: f"{len(self.articulators)} articulators "
                                        f"({', '.join(dict.fromkeys(a.group for a in self.articulators))})",
            "ipa.txt": lambda: f"{len(self.phone_labels.foreign)} phones of other languages",
            "notation-arpabet.tsv": lambda: f"{len(self.phone_labels.arpabet)} ARPABET labels",
            "notation-xsampa.tsv": lambda: f"{len(self.phone_labels.xsampa)} X-SAMPA labels",
            "phonemap-mfa-swedish.tsv": lambda: f"{len(self.phone_labels.mfa_swedish.entries)} MFA labels",
            "contacts.rules": lambda: f"{len(self.contacts.classes)} contact classes, "
                                      f"{len(self.contacts.rules)} phone rules",
            "vowel_formants.tsv": lambda: f"{len(self.vowel_formants)} vowels",
        }
        return [(self.paths[name], summary[name]()) for name in RULE_FILES]


def _phone_table():
    from synth.phoneset import phone_table

    return phone_table()


def _symbol_map():
    from synth.formats import symbol_map

    return symbol_map()


def _paths(folder) -> dict[str, Path]:
    shipped = shipped_folder()
    paths = {name: shipped / name for name in RULE_FILES}
    if folder is None:
        return paths
    folder = Path(folder)
    if not folder.is_dir():
        raise IntraoralError(f"{folder}: --rules expects a folder of rule files")
    for name in FIXED_FILES:
        if (folder / name).is_file():
            raise IntraoralError(f"{folder / name}: the phone set and symbol map are shared by every stage, "
                                 f"model and file format; a rules folder cannot replace {name} (remove it)")
    for name in RULE_FILES:
        if name not in FIXED_FILES and (folder / name).is_file():
            paths[name] = folder / name
    return paths


def read_rule_file(path: Path) -> str:
    """The text of a rule file (UTF-8, optional BOM, or UTF-16 with BOM); unreadable: IntraoralError."""
    from synth.textfile import read_text_file

    return read_text_file(path, what="rule file")


def _parse_all(folder: Path | None, paths: dict[str, Path]) -> RuleSet:
    from rules.loader import parse_duration_rules, parse_lag_rules, parse_target_rules
    from synth.contacts import parse_contact_rules
    from synth.formant import parse_formant_rules
    from synth.normalise import parse_abbreviations
    from synth.phonemap import parse_label_tables
    from synth.syllabify import (parse_accent_rules, parse_inflection_rules, parse_onsets, parse_repairs,
                                 parse_stress_endings)
    from synth.vowel_fit import parse_vowel_table

    _phone_table()  # the phone set first: every other file is checked against it
    _symbol_map()

    def parsed(name, parse, text_first=False):
        path = paths[name]
        text = read_rule_file(path)
        return parse(text, path) if text_first else parse(path, text)

    from rules.articulators import parse_articulator_table

    table = parsed("articulators.txt", parse_articulator_table)
    names = table.names
    repairs, order = parsed("repair.txt", parse_repairs)
    return RuleSet(
        folder=folder,
        paths=MappingProxyType(dict(paths)),
        onsets=parsed("onsets.txt", parse_onsets),
        repairs=repairs,
        repair_order=order,
        stress_endings=parsed("stress.txt", parse_stress_endings),
        accent=parsed("accent.txt", parse_accent_rules),
        inflections=parsed("inflection.txt", parse_inflection_rules),
        abbreviations=parsed("abbreviations.txt", parse_abbreviations),
        durations=parsed("durations.rules", parse_duration_rules),
        targets=parsed("targets.rules", lambda path, text: parse_target_rules(path, text, names=names)),
        lags=parsed("lags.rules", lambda path, text: parse_lag_rules(path, text, names=names)),
        formants=parsed("formants.rules", parse_formant_rules, text_first=True),
        articulators=table,
        phone_labels=parse_label_tables({name: (paths[name], read_rule_file(paths[name])) for name in LABEL_FILES}),
        contacts=parsed("contacts.rules", parse_contact_rules),
        vowel_formants=MappingProxyType(parsed("vowel_formants.tsv", parse_vowel_table)),
    )


_default: RuleSet | None = None


def default_rules() -> RuleSet:
    """The shipped RuleSet, read once per process (:func:`forget_default_rules` after editing a
    shipped file in place, as ``intraoral fit epg --write`` without ``--rules`` does)."""
    global _default
    if _default is None:
        _default = _parse_all(None, _paths(None))
    return _default


def forget_default_rules() -> None:
    """Make the next :func:`default_rules` read the shipped files again."""
    global _default
    _default = None


def resolve(rules: RuleSet | None) -> RuleSet:
    """``rules``, or the shipped RuleSet for ``None`` (what every stage's ``rules=None`` means)."""
    if rules is None:
        return default_rules()
    if not isinstance(rules, RuleSet):
        raise TypeError(f"rules: expected a RuleSet or None, got {type(rules).__name__}")
    return rules
