"""``granflow bench readers``: reading, streaming and field cost against the raw h5py read.

The measurement lives beside the readers it times (:mod:`granflow.readers._bench`);
this file makes it one of the ``benchmarks/`` that ``granflow bench`` and ``make bench`` run.
"""

from granflow.readers._bench import main

if __name__ == "__main__":
    raise SystemExit(main())
