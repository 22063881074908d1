"""Where the public LiDAR samples live: $FLIGHTTEST_LIDAR_DIR, else ../shared/data/lidar
beside the repository (they are read in place, never copied into the repo)."""
from __future__ import annotations

import os
from pathlib import Path

ENV = "FLIGHTTEST_LIDAR_DIR"
REPO = Path(__file__).resolve().parents[3]


def sample_dir() -> Path | None:
    """The sample folder, or None when it is not there."""
    folder = Path(os.environ.get(ENV) or REPO.parent / "shared" / "data" / "lidar")
    return folder if folder.is_dir() else None
