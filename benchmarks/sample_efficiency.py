"""
``python benchmarks/sample_efficiency.py ...``: the same as ``sb3-npg bench sample_efficiency ...`` (see
:mod:`sb3_npg.benchmarks.sample_efficiency`).
"""

from sb3_npg.benchmarks.sample_efficiency import main

if __name__ == "__main__":
    main()
