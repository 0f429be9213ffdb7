"""Load order of the two LLVMs a process can hold: triton's and Mesa's.

With the torch that pip installs by default (a CUDA build, with ``triton``), a process
that first renders with MuJoCo under Mesa (EGL or OSMesa, ``llvmpipe`` on a CPU) and then
imports ``triton`` dies with a segmentation fault inside triton's module initialisation.
``diffusers`` reaches ``import triton`` through ``torch._dynamo`` (``has_triton_package``),
so sampling after a render crashed ``dexnoma demo``.

Why: ``triton/_C/libtriton.so`` links its own LLVM statically and exports those symbols
(about 24,000 ``llvm::`` symbols, default visibility, no ``-Bsymbolic``). Mesa's
``swrast_dri.so`` loads the system ``libLLVM-*.so`` into the process's global symbol
scope. When libtriton is loaded after it, the dynamic linker binds libtriton's own calls
into LLVM to the system LLVM's definitions (symbol interposition), and triton's static
initialisers run another LLVM version's code on their data. Loaded the other way round,
libtriton is an ``RTLD_LOCAL`` extension module, its symbols stay out of the global scope
and both LLVMs work.

So everything in dexnoma that opens an OpenGL context calls :func:`load_triton_first`,
and everything that is about to import diffusers calls :func:`check_triton_loadable`,
which turns the crash into a one-line error when something outside dexnoma rendered first.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import sys

from dexnoma.errors import ConfigError


@functools.cache
def _triton_installed() -> bool:
    try:
        return importlib.util.find_spec("triton") is not None
    except (ImportError, ValueError):
        return False


def system_llvm_loaded() -> bool:
    """Whether a shared ``libLLVM`` (Mesa's) is mapped into this process (Linux only)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as maps:
            return any("libLLVM" in line for line in maps)
    except OSError:
        return False


def load_triton_first() -> None:
    """Import ``triton``, when it is installed and not yet imported, before an OpenGL
    context is created. A no-op with a CPU build of torch (no triton)."""
    if "triton" in sys.modules or not _triton_installed():
        return
    if system_llvm_loaded():
        return  # too late to reorder; check_triton_loadable reports it before the crash
    importlib.import_module("triton")


def check_triton_loadable() -> None:
    """Raise a ``ConfigError`` where importing triton now would crash the process: triton
    is installed but not imported, and Mesa's LLVM is already loaded."""
    if "triton" in sys.modules or not _triton_installed() or not system_llvm_loaded():
        return
    raise ConfigError(
        "an OpenGL renderer was opened before triton was imported, and importing it now "
        "would crash (two LLVMs); open renderers through dexnoma.sim.render.open_renderer, "
        "or import triton before the first mujoco.Renderer"
    )
