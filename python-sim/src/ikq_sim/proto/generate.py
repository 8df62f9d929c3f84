"""Generate the Python modules of the `ikq.v1` schema from `proto/ikq/v1/*.proto` (the one source
of truth, shared with Rust) with the protoc bundled in grpcio-tools. Run by `scripts/setup.sh`;
`python -m ikq_sim.proto.generate` does it by hand. The output (`ikq_sim/proto/ikq/v1/*_pb2.py`)
is not committed."""

from __future__ import annotations

import re
import shutil
import sys
import tempfile
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
OUT_DIR = PACKAGE_DIR / "ikq"


def proto_root() -> Path:
    """The schemas: `proto/`, linked into the package as `ikq_sim/proto/schemas`."""
    root = PACKAGE_DIR / "schemas"
    if not (root / "ikq" / "v1").is_dir():
        raise FileNotFoundError(f"no ikq/v1 schemas under {root}")
    return root


def generate() -> list[Path]:
    import grpc_tools
    from grpc_tools import protoc

    root = proto_root()
    files = sorted(str(p.relative_to(root)) for p in (root / "ikq" / "v1").glob("*.proto"))
    include = Path(grpc_tools.__file__).parent / "_proto"
    with tempfile.TemporaryDirectory() as tmp:
        rc = protoc.main(["protoc", f"-I{root}", f"-I{include}", f"--python_out={tmp}", *files])
        if rc != 0:
            raise RuntimeError(f"protoc failed ({rc}) on {files}")
        shutil.rmtree(OUT_DIR, ignore_errors=True)
        written = []
        for src in sorted(Path(tmp).rglob("*_pb2.py")):
            dst = OUT_DIR / src.relative_to(Path(tmp) / "ikq")
            dst.parent.mkdir(parents=True, exist_ok=True)
            text = re.sub(
                r"^from ikq\.v1 import",
                "from ikq_sim.proto.ikq.v1 import",
                src.read_text(),
                flags=re.M,
            )
            dst.write_text(text)
            written.append(dst)
    for d in (OUT_DIR, OUT_DIR / "v1"):
        (d / "__init__.py").write_text("")
    return written


def main() -> int:
    for p in generate():
        print(f"generated {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
