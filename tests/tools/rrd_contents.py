"""Print what an .rrd file holds, as JSON, with rerun's own reader (run it with .venv-viz's
python): its recordings, rows per entity on the timelines (static rows, such as styles and
fixed boxes, under "<path>#static"), and the text of every TextDocument.

    .venv-viz/bin/python tests/tools/rrd_contents.py run.rrd
"""

from __future__ import annotations

import json
import sys

from rerun.chunk import RrdReader


def contents(path: str) -> dict:
    reader = RrdReader(path)
    out = {
        "recordings": [e.recording_id for e in reader.recordings() if e.kind == "recording"],
        "rows": {},
        "texts": {},
        "timelines": {},
    }
    for chunk in reader.store().stream():
        path = str(chunk.entity_path)
        key = f"{path}#static" if chunk.is_static else path
        out["rows"][key] = out["rows"].get(key, 0) + chunk.num_rows
        out["timelines"][path] = sorted(
            set(out["timelines"].get(path, [])) | set(chunk.timeline_names)
        )
        batch = chunk.to_record_batch()
        if "TextDocument:text" in batch.schema.names:
            texts = batch.column(batch.schema.names.index("TextDocument:text")).to_pylist()
            out["texts"].setdefault(path, []).extend(t[0] for t in texts if t)
    return out


if __name__ == "__main__":
    print(json.dumps(contents(sys.argv[1])))
