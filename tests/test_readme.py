"""The README's Python API examples run as written (with small videos, in a temporary folder)."""

from __future__ import annotations

import re
import shutil

import av

from conftest import REPO


def python_blocks() -> list[str]:
    text = (REPO / "README.md").read_text(encoding="utf-8")
    api = text[text.index("## Python API"):text.index("## Layout")]
    return re.findall(r"```python\n(.*?)```", api, flags=re.S)


def test_readme_python_api_examples_run(tmp_path, monkeypatch):
    whole_job, stages = python_blocks()
    monkeypatch.chdir(tmp_path)
    exec(compile(stages, "README.md (stages)", "exec"), {})
    assert (tmp_path / "kjolar.TextGrid").stat().st_size > 0 and (tmp_path / "kjolar.wav").stat().st_size > 0
    shutil.copy("kjolar.TextGrid", "their.TextGrid")
    shutil.copy("kjolar.wav", "their.wav")
    small = whole_job.replace('size="640x480"', 'size="96x72"') + "\n"
    small = small.replace('write_video("synced.mp4", view="palate")', 'write_video("synced.mp4", view="palate", size="96x72")')
    exec(compile(small, "README.md (whole job)", "exec"), {})
    for name in ("sju.mp4", "synced.mp4"):
        with av.open(name) as container:
            assert [s.type for s in container.streams] == ["video", "audio"] or \
                   sorted(s.type for s in container.streams) == ["audio", "video"]


def test_readme_rendering_example_runs(tmp_path, monkeypatch):
    text = (REPO / "README.md").read_text(encoding="utf-8")
    section = text[text.index("## Rendering and video"):text.index("## Python API")]
    (block,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    monkeypatch.chdir(tmp_path)
    exec(compile(block.replace("(640, 480)", "(96, 72)"), "README.md (rendering)", "exec"), {})
    with av.open("out.mp4") as container:
        assert container.streams.video[0].codec_context.width == 96


def test_rules_readme_ruleset_example_runs(capsys):
    text = (REPO / "rules" / "README.md").read_text(encoding="utf-8")
    (block,) = re.findall(r"```python\n(.*?)```", text[:text.index("## Common syntax")], flags=re.S)
    exec(compile(block, "rules/README.md (RuleSet)", "exec"), {})
    assert "contact classes;" in capsys.readouterr().out
