"""Contact sheets: many small frames laid out in one labelled PNG a person can look at."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def tile_rows(rows: list[np.ndarray], labels: list[str], columns: int = 1, label_height: int = 14) -> np.ndarray:
    """Lay out labelled image strips (each ``(H, W_i, 3)`` uint8) in a grid; returns ``(H_total, W_total, 3)``."""
    height = max(row.shape[0] for row in rows) + label_height
    width = max(row.shape[1] for row in rows)
    n_grid_rows = -(-len(rows) // columns)
    sheet = np.full((n_grid_rows * height, columns * width, 3), 255, np.uint8)
    for index, (row, label) in enumerate(zip(rows, labels)):
        top, left = (index // columns) * height, (index % columns) * width
        sheet[top + label_height : top + label_height + row.shape[0], left : left + row.shape[1]] = row
        cv2.putText(sheet, label, (left + 2, top + label_height - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
    return sheet


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB uint8 image ``(H, W, 3)`` as PNG, creating folders; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.ascontiguousarray(image[:, :, ::-1])):
        raise OSError(f"Could not write the image {path}.")
    return path
