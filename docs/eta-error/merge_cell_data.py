"""The cell-level model's dataset: the generated floors' dataset and the MovingAI-style
warehouses' one in one folder (links to their samples and one manifest), as ``dms-cell.pt``
was trained on. The first keeps its splits; of the second, two warehouses (one of each aisle
width) are the validation maps and the others train; no MovingAI-style map is a test map
(the held-out check is ``warehouse-10-20-10-2-2``, on no list).

    python docs/eta-error/merge_cell_data.py data/cell data/wh data/cell-mix
"""

from __future__ import annotations

import json
import sys
from collections import Counter
from pathlib import Path

VALIDATION = ("wh-12-14-8-2-1-m15.map", "wh-11-18-9-2-2-m22.map")


def merge(generated: Path, warehouses: Path, out: Path) -> Counter[str]:
    out.mkdir(parents=True, exist_ok=True)
    first = json.loads((generated / "manifest.json").read_text())
    second = json.loads((warehouses / "manifest.json").read_text())
    rows = []
    for folder, manifest, tag in ((generated, first, "c"), (warehouses, second, "w")):
        for row in manifest["samples"]:
            row = dict(row)
            if tag == "w":
                row["split"] = ("val" if Path(row.get("map_file") or "").name in VALIDATION
                                else "train")
            name = f"{tag}-{row['file']}"
            link = out / name
            if not link.exists():
                link.symlink_to((folder / row["file"]).resolve())
            row["file"] = name
            rows.append(row)
    merged = {**first, "samples": rows, "map_files": first["map_files"] + second["map_files"]}
    (out / "manifest.json").write_text(json.dumps(merged, indent=1))
    return Counter(r["split"] for r in rows)


if __name__ == "__main__":
    print(dict(merge(Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3]))))
