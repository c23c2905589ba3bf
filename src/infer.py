"""`python -m src.infer`: the former name of `python -m src.inference` (same arguments)."""

from src.inference.cli import main

if __name__ == "__main__":
    main()
