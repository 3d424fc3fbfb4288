"""``python -m screwerr``: the ``screwerr`` command."""

from screwerr.cli.main import main

if __name__ == "__main__":
    main()
