"""Build the default speaker model file (deterministic): ``python tools/build_model.py [-o FILE]``.

Same as ``intraoral model build``; writes ``synth/models/default_speaker.npz`` by default.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synth.model import DEFAULT_MODEL_PATH, save_model  # noqa: E402
from synth.model_builder import build_model_with_candidates  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("-o", "--output", default=str(DEFAULT_MODEL_PATH))
    args = parser.parse_args(argv)
    save_model(build_model_with_candidates(), args.output)
    print(args.output)
    return 0


if __name__ == "__main__":
    sys.exit(main())
