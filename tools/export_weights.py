"""Strip a training checkpoint to the shipped fp16 weights.

python tools/export_weights.py runs/compact/best.pt src/sandreg/models/weights/sreg-compact.pt
"""

from __future__ import annotations

import sys

from sandreg.models.checkpoint import export_weights

if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    export_weights(sys.argv[1], sys.argv[2])
    print(f"wrote {sys.argv[2]}")
