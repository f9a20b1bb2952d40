"""The README's dataset picture: one frame's points by class beside its ORAD voxels.

Run: ``python bench/dataset_figure.py DIR [--sequence 000000] [--frame 60]
[--out bench/figures/dataset_frame.png]`` on a folder ``offroad dataset`` wrote.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from offroad.envs.dataset import OccupancyDataset
from offroad.envs.figures import dataset_frame_figure
from offroad.mapping.atomic import atomic_write_bytes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("dataset")
    parser.add_argument("--sequence", default="000000")
    parser.add_argument("--frame", type=int, default=60)
    parser.add_argument("--out", default="bench/figures/dataset_frame.png")
    args = parser.parse_args()
    data = OccupancyDataset(args.dataset)
    i = data.index.index((args.sequence, args.frame))
    sample = data[i]
    title = (
        f"sequence {args.sequence}, frame {args.frame}: {len(sample['points']):,} points, "
        f"{len(sample['gt_voxels']):,} ground-truth voxels "
        f"({len(sample['gt_visible_voxels']):,} reached by the beams)"
    )
    atomic_write_bytes(Path(args.out), dataset_frame_figure(sample, title))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
