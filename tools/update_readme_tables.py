"""Rewrite the README's generated tables (scene keys, result schema) from the code.

    python tools/update_readme_tables.py

tests/test_readme.py fails while they differ.
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from netmodel.scene import keys_table
from netmodel.schema import markdown_tables

path = ROOT / "README.md"
text = path.read_text()
start = text.index("| key | unit | default | allowed | meaning |")
end = text.index("\n\n", start)
text = text[:start] + keys_table() + text[end:]
start = text.index("Every drying run:")
end = text.index("Snapshots are numbered in time order.")
text = text[:start] + markdown_tables() + "\n\n" + text[end:]
path.write_text(text)
