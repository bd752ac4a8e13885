"""``python -m sweeps``: the ``stewart-sweep`` command."""

from .cli import console

if __name__ == "__main__":
    console()
