"""The Caffe importer's public names (src/caffe_import/): `from src.models.caffe import load_caffe_segnet`.
The code lives outside src/models, so that editing it leaves the trainings, which never run it, up to date."""

from src.caffe_import import *  # noqa: F403
from src.caffe_import import __all__  # noqa: F401
