"""Regenerate the README's demo tables and its opening picture from one run of the demo.

    python examples/update_readme.py

Runs what `navgis demo` runs (in a temporary folder), copies the side-by-side picture to
resources/demo-map.png and rewrites the README's <!-- demo-scores --> and <!-- demo-summary -->
blocks; tests/test_end_to_end.py checks that README and demo agree.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def replace_block(text: str, name: str, body: str) -> str:
    start, end = f"<!-- {name} -->", f"<!-- /{name} -->"
    if start not in text or end not in text:
        sys.exit(f"README.md has no {start} ... {end} block")
    head, rest = text.split(start, 1)
    return head + start + "\n" + body + "\n" + end + rest.split(end, 1)[1]


def main() -> None:
    from navgis.demo import difference_line, georeference_note, markdown_table, run_demo, speed_line

    with tempfile.TemporaryDirectory() as tmp:
        demo = run_demo(Path(tmp))
        shutil.copyfile(demo.picture, REPO / "resources" / "demo-map.png")
        readme = REPO / "README.md"
        text = readme.read_text(encoding="utf-8")
        text = replace_block(text, "demo-scores", markdown_table(demo, with_time=False))
        summary = "\n\n".join([difference_line(demo), georeference_note(demo), speed_line(demo)])
        text = replace_block(text, "demo-summary", summary)
        readme.write_text(text, encoding="utf-8")
        print(markdown_table(demo))


if __name__ == "__main__":
    main()
