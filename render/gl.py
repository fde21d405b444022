"""The offscreen OpenGL context: moderngl on a standalone EGL context (no display, no GPU needed).

On a machine without a GPU, Mesa's llvmpipe renders in software. When EGL or OpenGL cannot be
loaded, :func:`create_context` raises :class:`~synth.errors.MissingDependencyError` with one line
saying which Debian packages to install.
"""

from __future__ import annotations

import os

from synth.errors import MissingDependencyError

GL_VERSION = 330
"""The OpenGL core version the shaders are written for (``#version 330``)."""

INSTALL_HINT = "install the Debian packages libegl1 libgl1 libgl1-mesa-dri (EGL, OpenGL and Mesa's software renderer)"


def create_context():
    """A new standalone moderngl context on EGL, requiring OpenGL 3.3 core.

    Raises :class:`MissingDependencyError` (one line) when moderngl, EGL or OpenGL is unavailable.
    ``INTRAORAL_EGL_LIBRARY`` (or glcontext's own ``GLCONTEXT_LINUX_LIBEGL``) names another EGL
    library, ``INTRAORAL_GL_LIBRARY`` (``GLCONTEXT_LINUX_LIBGL``) another OpenGL library.
    """
    try:
        import moderngl
    except ImportError as exc:  # the wheel is a dependency, but say so clearly when it is missing
        raise MissingDependencyError(f"rendering needs the Python package moderngl ({exc}); "
                                     "reinstall intraoral with its dependencies") from None
    try:
        libraries = {key: os.environ[name] for key, name in (("libegl", "INTRAORAL_EGL_LIBRARY"),
                                                              ("libgl", "INTRAORAL_GL_LIBRARY"))
                     if os.environ.get(name)}
        ctx = moderngl.create_standalone_context(backend="egl", require=GL_VERSION, **libraries)
    except Exception as exc:  # glcontext raises plain Exception ("libEGL.so.1 not loaded", ...)
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise MissingDependencyError(f"cannot create an OpenGL context through EGL ({reason}); "
                                     f"{INSTALL_HINT}") from None
    return ctx
