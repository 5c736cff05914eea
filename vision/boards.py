"""Calibration-board specifications: ``checkerboard:COLSxROWS:SQUARE_MM`` and
``charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT``.

COLSxROWS counts *inner* corners (OpenCV's pattern size), so a ChArUco board of
``COLSxROWS`` inner corners has ``(COLS+1) x (ROWS+1)`` squares.  The plane frame of
a board: origin at the first inner corner, x along the first row, y along the
columns, millimetres.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import cv2
import numpy as np

from common.errors import ConfigError

_BOARD_RE = re.compile(r"^(checkerboard|charuco):(\d+)x(\d+):([0-9.]+)(?::([0-9.]+):([A-Za-z0-9_]+))?$")


def aruco_dictionary(name: str):
    """The OpenCV predefined ArUco dictionary called ``name`` (``DICT_5X5_100`` or ``5X5_100``)."""
    key = name.upper()
    if not key.startswith("DICT_"):
        key = "DICT_" + key
    if not hasattr(cv2.aruco, key):
        known = sorted(k for k in dir(cv2.aruco) if k.startswith("DICT_"))
        raise ConfigError(f"unknown ArUco dictionary {name!r}; use one of {', '.join(known)}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, key))


@dataclass(frozen=True)
class BoardSpec:
    kind: str  # "checkerboard" | "charuco"
    cols: int  # inner corners along a row (x)
    rows: int  # inner corners along a column (y)
    square_mm: float
    marker_mm: float | None = None
    dictionary: str | None = None

    @classmethod
    def parse(cls, text: str) -> BoardSpec:
        m = _BOARD_RE.match(text.strip())
        if not m:
            raise ConfigError(
                f"bad board {text!r}: use checkerboard:COLSxROWS:SQUARE_MM or "
                "charuco:COLSxROWS:SQUARE_MM:MARKER_MM:DICT (COLSxROWS counts inner corners, "
                "e.g. checkerboard:9x6:25 or charuco:6x4:30:22:DICT_5X5_100)")
        kind, cols, rows, sq, mk, dic = m.groups()
        cols, rows, sq = int(cols), int(rows), float(sq)
        if cols < 2 or rows < 2 or sq <= 0:
            raise ConfigError(f"bad board {text!r}: need at least 2x2 inner corners and a positive "
                              "square size")
        if kind == "checkerboard":
            if mk is not None:
                raise ConfigError(f"bad board {text!r}: a checkerboard takes only COLSxROWS:SQUARE_MM")
            return cls(kind, cols, rows, sq)
        if mk is None:
            raise ConfigError(f"bad board {text!r}: a ChArUco board needs MARKER_MM and DICT")
        mk = float(mk)
        if not 0 < mk < sq:
            raise ConfigError(f"bad board {text!r}: the marker size must be positive and below the "
                              "square size")
        aruco_dictionary(dic)
        return cls(kind, cols, rows, sq, mk, dic)

    def __str__(self) -> str:
        base = f"{self.kind}:{self.cols}x{self.rows}:{self.square_mm:g}"
        if self.kind == "charuco":
            base += f":{self.marker_mm:g}:{self.dictionary}"
        return base

    def object_points(self) -> np.ndarray:
        """(COLS*ROWS, 3) inner-corner coordinates in the plane frame (mm), row by row."""
        jj, ii = np.mgrid[0:self.rows, 0:self.cols]
        pts = np.stack([ii.ravel() * self.square_mm, jj.ravel() * self.square_mm, np.zeros(ii.size)], axis=1)
        return pts.astype(np.float64)

    def charuco_board(self):
        """The ``cv2.aruco.CharucoBoard``; its frame origin is the outer top-left corner."""
        if self.kind != "charuco":
            raise ConfigError(f"{self} is not a ChArUco board")
        if self.marker_mm is None or self.dictionary is None:
            raise ConfigError(f"{self}: a ChArUco board needs its marker size and dictionary")
        return cv2.aruco.CharucoBoard((self.cols + 1, self.rows + 1), self.square_mm, self.marker_mm,
                                      aruco_dictionary(self.dictionary))

    def extent_mm(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) of the squares in the plane frame."""
        s = self.square_mm
        return (-s, -s, self.cols * s, self.rows * s)
