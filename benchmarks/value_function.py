"""
``python benchmarks/value_function.py ...``: the same as ``sb3-npg bench value_function ...`` (see
:mod:`sb3_npg.benchmarks.value_function`).
"""

from sb3_npg.benchmarks.value_function import main

if __name__ == "__main__":
    main()
