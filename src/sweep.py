"""`python -m src.sweep <overrides>`: a Hydra multirun of trainings, one results table at the end.
The code and its documentation are in src/train/sweep.py."""

if __name__ == "__main__":
    # Run the copy imported as src.train.sweep, not this __main__ module: joblib and submitit pickle the
    # task function and the callback by module name, and workers import src.train.sweep, not __main__.
    from src.train.sweep import cli

    cli()
