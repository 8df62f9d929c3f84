"""Print what an .rrd file holds, as JSON (`ikq_sim.rerun_bridge.rrd_contents`: recordings, rows
per entity, timelines, texts). Run it with .venv-viz's python, where rerun-sdk lives:

    .venv-viz/bin/python tests/tools/rrd_contents.py run.rrd
"""

from __future__ import annotations

import json
import sys

from ikq_sim.rerun_bridge import rrd_contents

if __name__ == "__main__":
    print(json.dumps(rrd_contents(sys.argv[1])))
