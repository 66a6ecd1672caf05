"""
The benchmarks, ``sb3-npg bench NAME [flags]`` (also ``python benchmarks/NAME.py`` in a source checkout): measuring
programs whose figures live in the results pages, each with the command that made them.
"""
