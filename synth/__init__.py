"""intraoral's engine: Swedish text -> Utterance -> Timeline -> Trajectories -> Shapes -> EPG, audio.

Each stage is one module with a plain function interface; the types passed between stages live in
:mod:`synth.types`. The order of the stages is written once, in :mod:`synth.pipeline`.
"""

from synth.errors import IntraoralError

__all__ = ["IntraoralError"]
