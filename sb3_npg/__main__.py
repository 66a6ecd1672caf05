"""``python -m sb3_npg COMMAND [flags]``: the same as ``sb3-npg`` (see :mod:`sb3_npg.cli`)."""

from sb3_npg.cli import main

if __name__ == "__main__":
    main()
