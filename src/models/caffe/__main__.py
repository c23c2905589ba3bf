"""`python -m src.models.caffe`: the Caffe importer's command line (src/caffe_import/cli.py)."""

from src.caffe_import.cli import main

main()
