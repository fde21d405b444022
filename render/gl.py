"""The offscreen OpenGL context: moderngl on a standalone EGL context (no display, no GPU needed).

On a machine without a GPU, Mesa's llvmpipe renders in software. When EGL or OpenGL cannot be
loaded, :func:`create_context` raises :class:`~synth.errors.MissingDependencyError` with one line
saying which Debian packages to install.
"""

from __future__ import annotations

from synth.errors import MissingDependencyError

GL_VERSION = 330
"""The OpenGL core version the shaders are written for (``#version 330``)."""

INSTALL_HINT = "install the Debian packages libegl1 libgl1 libgl1-mesa-dri (EGL, OpenGL and Mesa's software renderer)"


def create_context():
    """A new standalone moderngl context on EGL, requiring OpenGL 3.3 core.

    Raises :class:`MissingDependencyError` (one line) when moderngl, EGL or OpenGL is unavailable.
    ``GLCONTEXT_LINUX_LIBEGL`` / ``GLCONTEXT_LINUX_LIBGL`` (read by glcontext) choose other libraries.
    """
    try:
        import moderngl
    except ImportError as exc:  # the wheel is a dependency, but say so clearly when it is missing
        raise MissingDependencyError(f"rendering needs the Python package moderngl ({exc}); "
                                     "reinstall intraoral with its dependencies") from None
    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=GL_VERSION)
    except Exception as exc:  # glcontext raises plain Exception ("libEGL.so.1 not loaded", ...)
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise MissingDependencyError(f"cannot create an OpenGL context through EGL ({reason}); "
                                     f"{INSTALL_HINT}") from None
    return ctx
