"""Running the deployed model on a camera stream (thesis Sec. V-B/V-C): frames from an image, a
folder of images or a video (`sources`), the network in PyTorch or ONNX Runtime (`backends`), the
robot's region of interest and the CoM policy per frame (`pipeline`), and the pictures a person
looks at (`overlays`). The command line is `python -m src.inference` (src/inference/cli.py)."""
