"""The sampled controller as C99 code (``mrac-analysis codegen``; docs/codegen.md).

* :mod:`.generate` — the design the C equals, the checks, the files (:func:`generate_c`,
  :func:`write_c`),
* :mod:`.emit` — the text of ``<prefix>.h`` / ``<prefix>.c`` (:class:`CSource`),
* :mod:`.printing` — sympy expressions as C in the kernel's evaluation order,
* :mod:`.laws` — each supported adaptive law as C,
* :mod:`.measure` — compiling the C and replaying a sampled run through it (ctypes).
"""

from __future__ import annotations

from .emit import CSource
from .generate import codegen_design, generate_c, write_c

__all__ = ["CSource", "codegen_design", "generate_c", "write_c"]
