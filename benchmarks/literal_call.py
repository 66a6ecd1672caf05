"""
``python benchmarks/literal_call.py ...``: the same as ``sb3-npg bench literal_call ...`` (see
:mod:`sb3_npg.benchmarks.literal_call`).
"""

from sb3_npg.benchmarks.literal_call import main

if __name__ == "__main__":
    main()
