"""
``python benchmarks/value_fit_cost.py ...``: the same as ``sb3-npg bench value_fit_cost ...`` (see
:mod:`sb3_npg.benchmarks.value_fit_cost`).
"""

from sb3_npg.benchmarks.value_fit_cost import main

if __name__ == "__main__":
    main()
