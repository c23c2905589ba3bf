"""`python -m src.models.caffe`: the command line of src/models/caffe/cli.py."""

from src.models.caffe.cli import main

main()
