"""A reader process for the concurrency tests: reads a live run over and over.

Prints one line of JSON: frames read correctly, opens, the errors seen (by class) and the
frames whose values were wrong (never allowed).
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import numpy as np
from helpers import frame


def main(path: str, seconds: float, n: int) -> None:
    from granflow.errors import TrajectoryError
    from granflow.h5md import H5MDSource

    warnings.simplefilter("ignore")
    good = opens = 0
    errors: dict[str, int] = {}
    wrong: list = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            with H5MDSource(path) as src:
                opens += 1
                for t in range(src.n_frames):
                    step = int(src.step[t])
                    x = src.read("position", t)
                    v = src.read("velocity", t)
                    want = frame(step // 10, n)
                    if not (
                        np.array_equal(x, want["position"]) and np.array_equal(v, want["velocity"])
                    ):
                        wrong.append([t, step, float(np.abs(x).max())])
                    else:
                        good += 1
        except TrajectoryError as exc:
            key = type(exc).__name__ + ": " + str(exc)[-120:]
            errors[key] = errors.get(key, 0) + 1
        except Exception as exc:  # noqa: BLE001 - counted, and the test fails on it
            key = "UNDOCUMENTED " + type(exc).__name__ + ": " + str(exc)[:80]
            errors[key] = errors.get(key, 0) + 1
    print(
        json.dumps(
            {
                "good": good,
                "opens": opens,
                "errors": errors,
                "wrong": wrong[:20],
                "n_wrong": len(wrong),
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1], float(sys.argv[2]), int(sys.argv[3]))
