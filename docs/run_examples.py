"""Execute every ```python block of README.md and docs/*.md, so documented examples cannot rot.

Blocks of one page run in order in one namespace, in a temporary working directory. A block
whose first line is ``# not run`` is skipped. Exit 1 naming the page and block on the first
failure.
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
import traceback
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def main() -> int:
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    count = 0
    for page in pages:
        blocks = BLOCK.findall(page.read_text(encoding="utf-8"))
        if not blocks:
            continue
        # A real module, so that what a page defines (a dataclass, a pickled object) can find
        # its module the way it would in a user's file.
        module = types.ModuleType("__docs__")
        sys.modules[module.__name__] = module
        namespace = module.__dict__
        with tempfile.TemporaryDirectory() as tmp:
            cwd = os.getcwd()
            os.chdir(tmp)
            try:
                for index, code in enumerate(blocks, start=1):
                    if code.lstrip().startswith("# not run"):
                        continue
                    try:
                        exec(compile(code, f"{page.name}[block {index}]", "exec"), namespace)
                    except Exception:
                        traceback.print_exc()
                        print(f"docs example failed: {page.relative_to(ROOT)} block {index}",
                              file=sys.stderr)
                        return 1
                    count += 1
            finally:
                os.chdir(cwd)
    print(f"ran {count} documentation examples")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
