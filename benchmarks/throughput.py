"""
``python benchmarks/throughput.py ...``: the same as ``sb3-npg bench throughput ...`` (see
:mod:`sb3_npg.benchmarks.throughput`).
"""

from sb3_npg.benchmarks.throughput import main

if __name__ == "__main__":
    main()
