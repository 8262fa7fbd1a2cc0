"""``python -m focalad_rl`` is the ``focalad-rl`` command."""

from focalad_rl.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
