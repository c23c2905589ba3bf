"""What every stage runs: the settings (config/), the errors, atomic writes, the paths and shapes of the
pipeline's files, the terrain classes and the stage runner. dvc.yaml lists this package once per stage."""
