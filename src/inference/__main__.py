"""`python -m src.inference`: the deployed model on images or a video, frame by frame (Sec. V-B)."""

from src.inference.cli import main

if __name__ == "__main__":
    main()
