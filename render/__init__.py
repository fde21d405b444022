"""Offscreen moderngl/EGL renderer, video/audio muxing and plots.

``synth/`` never imports this package; it takes ``synth`` types and turns them into pictures.
"""
